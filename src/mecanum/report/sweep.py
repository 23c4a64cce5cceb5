"""Report layer of ``mecanum sweep``: ``sweep.nc``, ``sweep.csv`` and ``sweep.png``.

Each file is written whole (:func:`mecanum.report.outputs.atomic_file`: a temporary file beside
the target, renamed onto it). CSV numbers are Python's shortest round-trip decimals (``repr``).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mecanum.report.outputs import atomic_file

if TYPE_CHECKING:
    import numpy as np
    import xarray as xr
    from matplotlib.figure import Figure

__all__ = ["NETCDF_ENGINE", "sweep_figure", "write_sweep", "write_sweep_csv", "write_sweep_netcdf", "write_sweep_png"]

#: The netCDF engine (the ``sweep`` extra installs h5netcdf and h5py).
NETCDF_ENGINE = "h5netcdf"


def write_sweep_netcdf(ds: xr.Dataset, path: str | Path) -> Path:
    """``ds`` as netCDF-4 (h5netcdf engine), atomically (:func:`mecanum.report.outputs.atomic_file`)."""
    try:  # a Dask client alive in this process would make xarray take a distributed write lock
        import dask

        local = dask.config.set(scheduler="synchronous")
    except ImportError:  # pragma: no cover - xarray without dask
        from contextlib import nullcontext

        local = nullcontext()
    with local:
        data = ds.to_netcdf(engine=NETCDF_ENGINE)
    target = Path(path)
    with atomic_file(target) as fh:
        fh.write(bytes(data))
    return target


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def write_sweep_csv(ds: xr.Dataset, path: str | Path) -> Path:
    """One row per grid point (:func:`mecanum.sweep.sweep_rows`); empty cells where a failed point has
    no figure."""
    from mecanum.sweep import sweep_rows

    header, rows = sweep_rows(ds)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow([_cell(v) for v in row])
    target = Path(path)
    with atomic_file(target) as fh:
        fh.write(buf.getvalue().encode("utf-8"))
    return target


def _series(ds: xr.Dataset) -> tuple[str, np.ndarray, np.ndarray, bool, list[dict[str, int]]]:
    """The first grid axis (its name, values, x positions, whether numeric) and one selection per
    combination of the other axes (a series each)."""
    from itertools import product

    import numpy as np

    grid = list(ds["on_time"].dims)
    first, others = grid[0], grid[1:]
    xs = ds[first].values
    numeric = np.issubdtype(xs.dtype, np.number)
    pos = xs.astype(float) if numeric else np.arange(xs.size, dtype=float)
    combos = [dict(zip(others, c)) for c in product(*(range(ds.sizes[d]) for d in others))]
    return first, xs, pos, bool(numeric), combos


def _panel(ax, ds: xr.Dataset, values, low, high, ylabel: str, legend: bool) -> None:  # type: ignore[no-untyped-def]
    """One panel: ``values(sel)`` and its interval ``low(sel)``, ``high(sel)`` along the first grid
    axis, a series per combination of the others (offset sideways when the axis is not numeric)."""
    import numpy as np

    first, xs, pos, numeric, combos = _series(ds)
    width = 0.0 if numeric or len(combos) == 1 else 0.6 / len(combos)
    for c, sel in enumerate(combos):
        p, lo, hi = values(sel), low(sel), high(sel)
        shift = (c - (len(combos) - 1) / 2) * width
        label = ", ".join(f"{d}={ds[d].values[i]}" for d, i in sel.items()) or None
        ax.errorbar(pos + shift, p, yerr=np.vstack([p - lo, hi - p]), marker="o", capsize=3,
                    linestyle="-" if numeric else "none", label=label)
    unit = ds[first].attrs.get("units", "")
    ax.set_xlabel(f"{first} ({unit})" if unit else f"{first} (no unit)" if numeric else first)
    if not numeric:
        ax.set_xticks(pos, [str(v) for v in xs])
        ax.set_xlim(-0.5, xs.size - 0.5)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if legend and combos and combos[0]:
        ax.legend(fontsize=8)


def sweep_figure(ds: xr.Dataset) -> Figure:
    """On-time probability across the grid with its Wilson 95 % interval: the first grid axis along
    x (its values, or their labels when not numeric), one series per combination of the others.
    A fleet sweep adds the share of robots on time and the time a robot was held at zones (s),
    each the mean over runs with its 95 % interval."""
    from matplotlib.figure import Figure

    fleet = bool(ds.attrs.get("fleet", 0))
    fig = Figure(figsize=(7.5, 4.5) if not fleet else (14.0, 4.5), layout="constrained")
    axes = fig.subplots(1, 3 if fleet else 1, squeeze=False)[0]
    ax = axes[0]
    _panel(ax, ds, lambda sel: ds["on_time"].isel(sel).values, lambda sel: ds["on_time_low"].isel(sel).values,
           lambda sel: ds["on_time_high"].isel(sel).values,
           "P(global mission on time) (fraction of runs)" if fleet else "P(on time) (fraction of runs)", True)
    ax.set_ylim(-0.02, 1.02)
    runs = ds.attrs.get("runs_per_point", "")
    title = (f"{ds.attrs.get('scenario', '')}: on time (≤ {ds.attrs.get('tolerance', '')} s late), "
             f"{runs} runs per point, Wilson 95 % intervals")
    if not fleet:
        ax.set_title(title, fontsize=10)
        return fig
    ax.set_title("global mission on time (Wilson 95 %)", fontsize=10)
    for ax, name, label in ((axes[1], "robots_on_time", "robots on time (fraction of robots)"),
                            (axes[2], "zone_held_mean", "time held at zones per robot (s)")):
        _panel(ax, ds, lambda sel, n=name: ds[n].isel(sel).values, lambda sel, n=name: ds[f"{n}_low"].isel(sel).values,
               lambda sel, n=name: ds[f"{n}_high"].isel(sel).values, label, False)
        ax.set_title(label.split(" (")[0] + ", mean over runs (95 %)", fontsize=10)
    axes[1].set_ylim(-0.02, 1.02)
    fig.suptitle(title, fontsize=10)
    return fig


def write_sweep_png(ds: xr.Dataset, path: str | Path) -> Path:
    """:func:`sweep_figure` as a PNG, atomically."""
    fig = sweep_figure(ds)
    target = Path(path)
    with atomic_file(target) as fh:
        fig.savefig(fh, format="png", dpi=120)
    return target


def write_sweep(ds: xr.Dataset, folder: str | Path, plots: bool = True) -> Sequence[str]:
    """Write ``sweep.nc``, ``sweep.csv`` and (with ``plots``) ``sweep.png`` into ``folder``; returns
    the names written."""
    folder = Path(folder)
    write_sweep_netcdf(ds, folder / "sweep.nc")
    write_sweep_csv(ds, folder / "sweep.csv")
    names = ["sweep.nc", "sweep.csv"]
    if plots:
        write_sweep_png(ds, folder / "sweep.png")
        names.append("sweep.png")
    return names

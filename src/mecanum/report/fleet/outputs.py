"""A fleet run's outputs together: the files of :mod:`mecanum.report.fleet.files` and, when asked
for, the figures of :mod:`mecanum.report.fleet.figures` (matplotlib, imported only then).
"""

from __future__ import annotations

from pathlib import Path

from mecanum.fleet.results import FleetResult
from mecanum.report.fleet.files import (
    FLEET_OUTPUTS,
    FLEET_REPORT,
    FLEET_SUMMARY,
    FLEET_TRAJECTORY,
    FLEET_TRAJECTORY_PARQUET,
    write_fleet_report,
    write_fleet_summary,
    write_fleet_trajectory,
    write_fleet_trajectory_parquet,
)
from mecanum.report.outputs import OutputFolder

__all__ = ["write_fleet_files", "write_fleet_outputs"]


def write_fleet_files(result: FleetResult, folder: str | Path, plots: bool = True, trajectory: str = "csv") -> list[Path]:
    """Write a fleet run's files into ``folder`` (e.g. the command line's staging folder):
    :data:`FLEET_SUMMARY`, the trajectory — :data:`FLEET_TRAJECTORY` (``trajectory="csv"``) or
    :data:`FLEET_TRAJECTORY_PARQUET` (``"parquet"``, needs pyarrow) — the figures when ``plots``
    (matplotlib) and :data:`FLEET_REPORT` linking them. Each file appears whole (atomically) but
    not together with the others: for that, write into an
    :class:`~mecanum.report.outputs.OutputFolder`'s stage, as :func:`write_fleet_outputs` does.
    Returns the paths, in the order written."""
    folder = Path(folder)
    if trajectory not in ("csv", "parquet"):
        raise ValueError(f"trajectory: must be 'csv' or 'parquet', got {trajectory!r}")
    track = (write_fleet_trajectory(result, folder / FLEET_TRAJECTORY) if trajectory == "csv"
             else write_fleet_trajectory_parquet(result, folder / FLEET_TRAJECTORY_PARQUET))
    written = [write_fleet_summary(result, folder / FLEET_SUMMARY), track]
    figures: dict[str, Path] = {}
    if plots:
        from mecanum.report.fleet.figures import fleet_figures

        for path in fleet_figures(result, folder):
            figures[path.stem] = path.relative_to(folder)
            written.append(path)
    written.append(write_fleet_report(result, folder / FLEET_REPORT, figures))
    return written


def write_fleet_outputs(result: FleetResult, out_dir: str | Path, plots: bool = True, command: str = "simulate",
                        trajectory: str = "csv") -> list[str]:
    """Write a fleet run's files (:func:`write_fleet_files`) so that they appear in ``out_dir``
    together, with ``<command>.manifest.json``, replacing the previous outputs of ``command``
    there (:class:`~mecanum.report.outputs.OutputFolder`, the protocol of ``mecanum simulate``);
    ``out_dir`` is created if needed. An exception leaves ``out_dir`` as it was. Returns the names
    written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with OutputFolder(out, command, FLEET_OUTPUTS) as folder:
        write_fleet_files(result, folder.stage, plots, trajectory)
        return folder.commit()

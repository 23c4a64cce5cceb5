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
    write_fleet_report,
    write_fleet_summary,
    write_fleet_trajectory,
)
from mecanum.report.outputs import OutputFolder

__all__ = ["write_fleet_files", "write_fleet_outputs"]


def write_fleet_files(result: FleetResult, folder: str | Path, plots: bool = True) -> list[Path]:
    """Write a fleet run's files into ``folder`` (e.g. the command line's staging folder):
    :data:`FLEET_SUMMARY`, :data:`FLEET_TRAJECTORY`, the figures when ``plots`` (matplotlib) and
    :data:`FLEET_REPORT` linking them. Each file appears whole (atomically) but not together with
    the others: for that, write into an :class:`~mecanum.report.outputs.OutputFolder`'s stage, as
    :func:`write_fleet_outputs` does. Returns the paths, in the order written."""
    folder = Path(folder)
    written = [write_fleet_summary(result, folder / FLEET_SUMMARY), write_fleet_trajectory(result, folder / FLEET_TRAJECTORY)]
    figures: dict[str, Path] = {}
    if plots:
        from mecanum.report.fleet.figures import fleet_figures

        for path in fleet_figures(result, folder):
            figures[path.stem] = path.relative_to(folder)
            written.append(path)
    written.append(write_fleet_report(result, folder / FLEET_REPORT, figures))
    return written


def write_fleet_outputs(result: FleetResult, out_dir: str | Path, plots: bool = True, command: str = "simulate") -> list[str]:
    """Write a fleet run's files (:func:`write_fleet_files`) so that they appear in ``out_dir``
    together, with ``<command>.manifest.json``, replacing the previous outputs of ``command``
    there (:class:`~mecanum.report.outputs.OutputFolder`, the protocol of ``mecanum simulate``);
    ``out_dir`` is created if needed. An exception leaves ``out_dir`` as it was. Returns the names
    written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with OutputFolder(out, command, FLEET_OUTPUTS) as folder:
        write_fleet_files(result, folder.stage, plots)
        return folder.commit()

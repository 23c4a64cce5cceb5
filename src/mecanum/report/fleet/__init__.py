"""The fleet report layer in one namespace: files and tables from
:mod:`mecanum.report.fleet.files` (no plotting library), figures from
:mod:`mecanum.report.fleet.figures` (matplotlib, imported on first use of a figure name).

``from mecanum.report.fleet import write_fleet_outputs`` writes a fleet run's
``fleet_summary.json``, ``fleet_trajectory.csv``, figures and ``fleet_report.md`` together.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from mecanum.report.fleet.files import (
    FLEET_FIGURE_NAMES,
    FLEET_OUTPUTS,
    FLEET_REPORT,
    FLEET_SUMMARY,
    FLEET_TRAJECTORY,
    FLEET_TRAJECTORY_COLUMNS,
    FLEET_TRAJECTORY_UNITS,
    fleet_batch_rows,
    fleet_batch_table,
    fleet_report_markdown,
    fleet_summary,
    write_fleet_report,
    write_fleet_summary,
    write_fleet_trajectory,
)
from mecanum.report.fleet.outputs import write_fleet_files, write_fleet_outputs

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from mecanum.report.fleet.figures import (
        FLEET_FIGURES,
        fleet_compare_figure,
        fleet_delay_figure,
        fleet_figures,
        fleet_montecarlo_figure,
        fleet_paths_figure,
        gantt_figure,
        robot_colors,
        zones_figure,
    )

_FIGURES = (
    "FLEET_FIGURES",
    "fleet_compare_figure",
    "fleet_delay_figure",
    "fleet_montecarlo_figure",
    "fleet_figures",
    "fleet_paths_figure",
    "gantt_figure",
    "robot_colors",
    "zones_figure",
)

__all__ = [
    "FLEET_FIGURES",
    "FLEET_FIGURE_NAMES",
    "FLEET_OUTPUTS",
    "FLEET_REPORT",
    "FLEET_SUMMARY",
    "FLEET_TRAJECTORY",
    "FLEET_TRAJECTORY_COLUMNS",
    "FLEET_TRAJECTORY_UNITS",
    "fleet_batch_rows",
    "fleet_batch_table",
    "fleet_compare_figure",
    "fleet_delay_figure",
    "fleet_montecarlo_figure",
    "fleet_figures",
    "fleet_paths_figure",
    "fleet_report_markdown",
    "fleet_summary",
    "gantt_figure",
    "robot_colors",
    "write_fleet_files",
    "write_fleet_outputs",
    "write_fleet_report",
    "write_fleet_summary",
    "write_fleet_trajectory",
    "zones_figure",
]


def __getattr__(name: str) -> Any:
    if name in _FIGURES:
        value = getattr(importlib.import_module(".figures", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_FIGURES))

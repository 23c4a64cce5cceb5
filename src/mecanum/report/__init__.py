"""The report layer: tables, output files, figures and animation of simulation results.

``tables``, ``files``, ``markdown``, ``outputs`` and ``bag`` need no plotting library; ``figures``,
``animation`` and ``sweep`` import matplotlib (Agg, no pyplot state): this is the only place in the
package that uses matplotlib.
Every name below is imported on first use (PEP 562), so importing one of them costs only its own
module: the command line loads rich tables, numba's CSV formatter and matplotlib only when a command
writes them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: Public name → the submodule of this package that defines it.
_EXPORTS: dict[str, str] = {
    "TRAJECTORY_COLUMNS": "files",
    "compare_row": "files",
    "dumps_json": "files",
    "summary": "files",
    "write_json": "files",
    "write_montecarlo": "files",
    "write_summary": "files",
    "write_text_atomic": "files",
    "write_trajectory_csv": "files",
    "compare_table": "tables",
    "mission_table": "tables",
    "montecarlo_table": "tables",
    "obstacle_table": "tables",
    "plan_table": "tables",
    "table2": "tables",
}

__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from mecanum.report.files import (
        TRAJECTORY_COLUMNS,
        compare_row,
        dumps_json,
        summary,
        write_json,
        write_montecarlo,
        write_summary,
        write_text_atomic,
        write_trajectory_csv,
    )
    from mecanum.report.tables import compare_table, mission_table, montecarlo_table, obstacle_table, plan_table, table2


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))

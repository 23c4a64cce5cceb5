"""The report layer: tables, output files, figures and animation of simulation results.

``tables`` and ``files`` need no plotting library. ``figures``, ``animation`` and ``markdown`` import
matplotlib (Agg, no pyplot state) and are imported on demand: this is the only place in the package
that uses matplotlib.
"""

from .files import (
    TRAJECTORY_COLUMNS,
    compare_row,
    summary,
    write_montecarlo,
    write_summary,
    write_text_atomic,
    write_trajectory_csv,
)
from .tables import compare_table, mission_table, montecarlo_table, obstacle_table, plan_table, table2

__all__ = [
    "TRAJECTORY_COLUMNS",
    "compare_row",
    "compare_table",
    "mission_table",
    "montecarlo_table",
    "obstacle_table",
    "plan_table",
    "summary",
    "table2",
    "write_montecarlo",
    "write_summary",
    "write_text_atomic",
    "write_trajectory_csv",
]

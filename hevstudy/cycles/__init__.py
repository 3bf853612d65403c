"""Drive cycles: the Cycle type, loading shipped and user CSV files, operations, a bus-line
builder and summary statistics. See docs/cycles.md.
"""

from hevstudy.cycles.busline import build_bus_line, run_profile
from hevstudy.cycles.core import Cycle, Intervals
from hevstudy.cycles.io import (
    STANDSTILL_MPS,
    cumulative_distance,
    grade_from_altitude,
    read_cycle_csv,
    write_cycle_csv,
)
from hevstudy.cycles.library import cycle_path, cycles_dir, list_cycles, load_cycle
from hevstudy.cycles.ops import (
    COMFORT_DECEL_MPS2,
    append_performance_cycle,
    coarsen_standstill,
    concatenate,
    insert_parking,
    mark_charging,
    performance_profile,
    repeat,
    resample,
)
from hevstudy.cycles.stats import cycle_stats, standstill_runs

__all__ = [
    "COMFORT_DECEL_MPS2",
    "STANDSTILL_MPS",
    "Cycle",
    "coarsen_standstill",
    "Intervals",
    "append_performance_cycle",
    "build_bus_line",
    "concatenate",
    "cumulative_distance",
    "cycle_path",
    "cycle_stats",
    "cycles_dir",
    "grade_from_altitude",
    "insert_parking",
    "list_cycles",
    "load_cycle",
    "mark_charging",
    "performance_profile",
    "read_cycle_csv",
    "repeat",
    "resample",
    "run_profile",
    "standstill_runs",
    "write_cycle_csv",
]

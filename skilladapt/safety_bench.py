"""Deprecated location of the fuzz benchmark: see :mod:`skilladapt.safety.fuzz` (``python -m skilladapt.safety``)."""

from skilladapt.safety.fuzz import EXPECTED, ROUTES, RouteReport, main, run_all, run_concurrent, run_guard_route
from skilladapt.safety.fuzz_cases import FUZZ_BOUNDS, GENERATORS, T_HOME, FuzzCase, fuzz_cases

__all__ = ["EXPECTED", "FUZZ_BOUNDS", "GENERATORS", "ROUTES", "T_HOME", "FuzzCase", "RouteReport", "fuzz_cases",
           "main", "run_all", "run_concurrent", "run_guard_route"]

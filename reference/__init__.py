"""The exact reference: the stick-slip oscillator on a harmonically moving plate.

Everything here follows the paper "A Simple Mechanical Model for a Wiper Blade Sliding
and Sticking Over a Windscreen" (equation numbers cited in docstrings).
"""

from .scenario import Scenario
from .solver import Event, Phase, Solution, solve
from .trajectory import PHASE_NAMES, REFERENCE, SLIDE_NEG, SLIDE_POS, STICK, RunInfo, Trajectory

__all__ = [
    "PHASE_NAMES",
    "REFERENCE",
    "SLIDE_NEG",
    "SLIDE_POS",
    "STICK",
    "Event",
    "Phase",
    "RunInfo",
    "Scenario",
    "Solution",
    "Trajectory",
    "solve",
]

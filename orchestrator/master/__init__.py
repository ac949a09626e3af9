"""The co-simulation master in libcosim's roles: ``execution`` (one run), ``algorithm`` (how the
components step, and the input modifiers), ``slave`` (one FMU instance), ``observers`` (who
watches), ``manipulators`` (who changes inputs over time), ``result`` (how a run ended)."""
from .execution import Execution
from .manipulators import Manipulator
from .observers import Observable, Observer, Progress, Recorder
from .result import Result

__all__ = ["Execution", "Manipulator", "Observable", "Observer", "Progress", "Recorder", "Result"]

"""The FMUs this project builds: one entry each, the one place their names are written.

Everything that runs "each FMU" reads this table: the builder (build_fmus.py), the FMU classes
(``fmu_class``: the class of that name in ``components/fmus/<module>.py``), the interop matrix (scripts/interop_matrix.py) and the tests (compliance, value
store, C host, OMSimulator); tests/test_layout.py fails if an FMU class is missing here or a
hand-kept list of FMU names appears elsewhere. It imports nothing (pythonfmu and the models stay
unloaded for a run that only asks a builder for its names).

Per FMU:
- ``module``: its module in components/fmus/ (default: the name in snake case, RudderAllocator ->
  rudder_allocator); the FMU bundles that module and what it imports, no more;
- ``alone``: Real inputs that make it do something when it runs by itself, which any FMI tool can
  pass (OMSimulator passes no String);
- ``exercise``: start values for hosts that take every type (the C host), a livelier case;
- ``refused``: a parameter and a value its initialization refuses (fmi2Error, named);
- ``label``: an allocator's suffix in the study's legends (SMC-CA, SMC rudder-only); a controller
  is named by its name;
- ``compared``: a controller that the study's laws campaigns compare behind the planned reference
  (``python ssp/make_scenarios.py`` writes them and its scenario 3 file from this table).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Fmu:
    name: str                                   # the FMU file's stem and its class's name
    role: str                                   # what it is in the loop
    alone: dict = field(default_factory=dict)
    exercise: dict = field(default_factory=dict)
    refused: tuple = ()
    module: str = ""
    label: str = ""     # in the study's legends: an allocator's suffix to its controller's name
    compared: bool = False  # a controller the study's laws campaigns compare (ssp/make_scenarios.py)

    @property
    def module_name(self) -> str:
        """Its module in components/fmus/."""
        return self.module or re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", self.name).lower()


FMUS = (
    Fmu("Plant", "plant", alone={"delta_cmd": 0.1},
        exercise={"delta_cmd": 0.1, "u_bow_cmd": 0.5, "U_cmd": 0.6}, refused=("T_U", -1.0)),
    Fmu("SMC", "controller", alone={"psi_d": 0.5}, exercise={"psi_d": 0.5, "U": 0.4}, refused=("lambda", -1.0),
        compared=True),
    Fmu("Allocator", "allocator", alone={"tau_c": 2.0}, exercise={"tau_c": 3.0, "U": 0.5}, refused=("W", 0.0),
        label="-CA"),
    Fmu("RudderAllocator", "allocator", alone={"tau_c": 1.0}, exercise={"tau_c": 1.0, "U": 0.8},
        refused=("U_min", 0.0), label=" rudder-only"),
    Fmu("PID", "controller", alone={"psi_d": 0.5}, exercise={"psi_d": 0.5, "U": 0.4}, refused=("Kp", -1.0)),
    Fmu("IntegralSMC", "controller", alone={"psi_d": 0.5}, exercise={"psi_d": 0.5, "U": 0.4},
        refused=("lambda", -1.0), compared=True),
    Fmu("Reference", "reference", alone={},
        exercise={"heading_table_deg": "0 30; 4 -60", "use_reference_model": True}, refused=("wn", 0.0)),
)
BY_NAME = {f.name: f for f in FMUS}
NAMES = tuple(BY_NAME)


def one_per_role() -> tuple[str, ...]:
    """The first FMU of each role (plant, controller, allocator, reference): a test too costly to
    run for every FMU runs for these."""
    return tuple({f.role: f.name for f in reversed(FMUS)}[role] for role in dict.fromkeys(f.role for f in FMUS))


def fmu_class(name: str):
    """The FMU class ``name`` (imports its module, and so the model it wraps)."""
    import importlib
    module = importlib.import_module(f"{__package__}.fmus.{BY_NAME[name].module_name}")
    return getattr(module, name)

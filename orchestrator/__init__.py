"""A generic fixed-step co-simulation master on fmpy, in libcosim's roles.

    import orchestrator
    result = orchestrator.simulate("ssp/scenario3.json", parameters={"controller.lambda": 2.0})
    result["plant.psi"], result.time, result.to_pandas()

Subpackages (docs/architecture.md has the map):

- ``systems``  the system files: data model, reading (JSON, SSP 1.0), checks against the FMUs;
- ``master``   execution, algorithm, slave, observers, manipulators, result;
- ``records``  the MCAP log (writer process), reading logs back, recovering a killed run's log;
- ``export``   SSP archives, container FMUs, running other masters (libcosim) for comparison;
- ``api``      ``simulate``, ``load``, ``check``;  ``cli``  ``python -m orchestrator``.

It knows nothing about the models it runs; FMU builders plug in through an entry point
(``builders``).
"""
__version__ = "0.2.0"

import atexit as _atexit

from .workdirs import remove_folders_of_ended_processes as _remove_folders_of_ended_processes

# The FMU folders of this process's ended children (a pool's terminated workers run no handler)
_atexit.register(_remove_folders_of_ended_processes)

# Loaded on first use, so that the log writer process (``python -m orchestrator.records.logwriter``)
# starts without importing fmpy and numpy.
_EXPORTS = {
    "simulate": "api", "load": "api", "check": "api", "ALL": "api",
    "System": "systems.model", "InvalidSystem": "errors", "RunFailed": "errors",
    "Result": "master.result", "Execution": "master.execution", "Observer": "master.observers",
    "Observable": "master.observers", "Recorder": "master.observers", "Manipulator": "master.manipulators",
    "Endpoint": "systems.model", "SteeringReplay": "master.steering", "Pacer": "master.pacing",
}
__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module 'orchestrator' has no attribute {name!r}")

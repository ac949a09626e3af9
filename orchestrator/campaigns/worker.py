"""A campaign's case, in a Dask worker: the checked system made once per worker process from the
payload's data (its FMUs the worker's own copies, shipping.py), one ``orchestrator.simulate`` of it
with the case's parameters, the metrics on every step, the row. It opens no path of the client's.
"""
from __future__ import annotations

import math
import os
import socket
import time
from pathlib import Path

from . import metrics as metric_kinds

_systems: dict = {}


def _system(payload: dict):
    """The checked system of this campaign, made once per worker process from the payload's data,
    its FMUs this worker's copies (FmuStore)."""
    from dataclasses import replace
    from ..api import check
    from .shipping import local_fmus, unstored
    key = (payload["system_key"], tuple(payload["experiment"]))
    system = _systems.get(key)
    if system is None:
        start, stop, step, algorithm = payload["experiment"]
        system = payload["system"]
        components = []
        for c in system.components:
            sha = payload["fmus"][c.name]
            if sha in unstored:
                raise RuntimeError(f"this worker cannot store its copy of {c.fmu_text} (sha256 {sha[:12]}...): "
                                   f"{unstored[sha]}; give the worker a writable local directory")
            if sha not in local_fmus:
                raise RuntimeError(f"this worker has no copy of {c.fmu_text} (sha256 {sha[:12]}...): the "
                                   f"FmuStore plugin did not run here")
            components.append(replace(c, fmu=local_fmus[sha]))
        system = check(replace(system, components=components).with_experiment(stop=stop, step=step,
                                                                                algorithm=algorithm))
        _systems.clear()
        _systems[key] = system
    return system


def run_case(payload: dict) -> dict:
    """One case: simulate, compute the metrics, return its row."""
    from ..api import TIMEOUT, simulate
    from ..errors import InvalidSystem
    from ..master.observers import Recorder

    import tempfile
    case = payload["case"]
    wall0 = time.perf_counter()
    row = {"status": "ok", "reason": ""}
    log = None
    name = f"{case['index']:06d}_{case['key']}.mcap"
    scratch = tempfile.mkdtemp(prefix="orchestrator-case-") if payload["keep_logs"] != "none" else None
    if payload["keep_logs"] == "all":
        log = Path(scratch) / name
    try:
        system = _system(payload).with_parameters(case["parameters"])
        # The metrics read every step, whatever output.output_interval keeps in the log.
        every_step = Recorder(payload["signals"], every=1)
        result = simulate(system, record=None, observers=[every_step], output=log, build=False,
                          timeout=payload["timeout_s"], handle_signals=False)
        if not result.completed:
            row["status"] = "timeout" if result.reason.startswith(TIMEOUT) else "fault"
            row["reason"] = result.reason
            if payload["keep_logs"] == "failed":  # the same run again, with its log (runs are deterministic)
                log = Path(scratch) / name
                simulate(system, record=None, output=log, build=False, timeout=payload["timeout_s"],
                         handle_signals=False)
        row.update(metric_kinds.compute(result, payload["metrics"]))
        row["steps"] = result.steps
        row["loop_s"] = result.timings.get("loop", math.nan)
    except InvalidSystem as err:
        row.update(status="fault", reason="; ".join(err.problems.errors))
    # the log goes back as bytes, for the client to write: the worker may share no folder with it
    row["log"] = name if log is not None and log.exists() else ""
    if row["log"]:
        row["log_bytes"] = log.read_bytes()
    if scratch is not None:
        import shutil
        shutil.rmtree(scratch, ignore_errors=True)
    row["wall_s"] = time.perf_counter() - wall0
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row

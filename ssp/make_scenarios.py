"""Write the scenario system files of docs/physics-corrections.md: ``python ssp/make_scenarios.py``.

The files are committed (they are what users read and edit); this script is the one place their
shared structure is written, and a test checks that the committed files are what it writes.

- scenarioN.json            SMC with the QP allocator (the paper's proposed SMC-CA)
- scenarioN_rudder.json     SMC with the rudder-only allocator (the paper's "without CA")
- scenarioN_pid.json        PID with the QP allocator (the paper's baseline)
- scenario3_paper_gains.json  SMC-CA with the paper's lambda=50, K=3, phi=0.01
- scenario3_refmodel.json   SMC-CA behind a reference model tuned towards the bang-bang bound
"""
from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent

SCENARIOS = {
    1: ("Constant reference: psi_d = 30 deg from t = 0", "0 30"),
    2: ("Small changes: 0 -> 10 deg at 5 s, 20 at 20 s, 10 at 35 s, 0 at 50 s, -10 at 65 s",
        "0 0; 5 10; 20 20; 35 10; 50 0; 65 -10"),
    3: ("Sudden change: psi_d = 30 deg until 30 s, then -60 deg (a 90 deg error at once)",
        "0 30; 30 -60"),
}
SPEED = "0 0.4; 40 0.8"  # m/s: the speed doubles at 40 s

VARIANTS = {
    "": ("SMC-CA: sliding-mode controller with QP control allocation", "SMC.fmu", "Allocator.fmu", {}),
    "_rudder": ("SMC without allocation: the whole demand on the rudder", "SMC.fmu",
                "RudderAllocator.fmu", {}),
    "_pid": ("PID (Kp=20, Ki=1.5, Kd=8) with QP control allocation", "PID.fmu", "Allocator.fmu", {}),
    "_paper_gains": ("SMC-CA with the paper's gains lambda=50, K=3 (constant), phi=0.01", "SMC.fmu",
                     "Allocator.fmu", {"lambda": 50.0, "K": 3.0, "gain_schedule": "constant", "phi": 0.01}),
    "_refmodel": ("SMC-CA behind the third-order reference model (wn=2, rate 0.32 rad/s, "
                  "acceleration 0.25 rad/s2), tuned towards the 6.0 s bang-bang bound", "SMC.fmu",
                  "Allocator.fmu", {}),
}
# Reference-model settings of the _refmodel variant (docs/results.md: how they were chosen).
REFERENCE_MODEL = {"use_reference_model": True, "wn": 2.0, "rate_max": 0.32, "accel_max": 0.25}

CONNECTIONS = [
    ("reference.psi_d", "controller.psi_d"),
    ("reference.psi_d_dot", "controller.psi_d_dot"),
    ("reference.psi_d_ddot", "controller.psi_d_ddot"),
    ("reference.U_cmd", "plant.U_cmd"),
    ("plant.psi", "controller.psi"),
    ("plant.r", "controller.r"),
    ("plant.U", "controller.U"),
    ("plant.U", "allocator.U"),
    ("controller.tau_c", "allocator.tau_c"),
    ("allocator.delta_cmd", "plant.delta_cmd"),
    ("allocator.u_bow_cmd", "plant.u_bow_cmd"),
]


def system(n: int, variant: str) -> dict:
    what, table = SCENARIOS[n]
    label, controller, allocator, gains = VARIANTS[variant]
    name = f"scenario{n}{variant}"
    return {
        "$schema": "../orchestrator/systems/system.schema.json",
        "name": name,
        "description": f"Scenario {n} ({what}); {label}.",
        "components": [
            {"name": "reference", "fmu": "../fmus/Reference.fmu",
             "parameters": {"heading_table_deg": table, "speed_table": SPEED,
                            **(REFERENCE_MODEL if variant == "_refmodel" else {})}},
            {"name": "controller", "fmu": f"../fmus/{controller}", "parameters": gains},
            {"name": "allocator", "fmu": f"../fmus/{allocator}", "parameters": {}},
            {"name": "plant", "fmu": "../fmus/Plant.fmu", "parameters": {"psi0": 0.0, "U0": 0.4}},
        ],
        "connections": [{"from": a, "to": b} for a, b in CONNECTIONS],
        "experiment": {"start": 0.0, "stop": 80.0, "step": 0.01},
        "algorithm": {"type": "gauss-seidel"},
        "output": {"mcap": f"runs/{name}.mcap"},
    }


def files() -> dict[str, str]:
    out = {}
    for n in SCENARIOS:
        for variant in ("", "_rudder", "_pid"):
            out[f"scenario{n}{variant}.json"] = json.dumps(system(n, variant), indent=2) + "\n"
    for variant in ("_paper_gains", "_refmodel"):
        out[f"scenario3{variant}.json"] = json.dumps(system(3, variant), indent=2) + "\n"
    return out


if __name__ == "__main__":
    for name, text in files().items():
        (HERE / name).write_text(text)
        print(f"wrote ssp/{name}")

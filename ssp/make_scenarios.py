"""Write the scenario system files of docs/physics-corrections.md: ``python ssp/make_scenarios.py``.

The files are committed (they are what users read and edit); this script is the one place their
shared structure is written, and a test checks that the committed files are what it writes.

- scenarioN.json            SMC with the QP allocator (the paper's proposed SMC-CA)
- scenarioN_rudder.json     SMC with the rudder-only allocator (the paper's "without CA")
- scenarioN_pid.json        PID with the QP allocator (the paper's baseline)
- scenario3_paper_gains.json  SMC-CA with the paper's lambda=50, K=3, phi=0.01
- scenarioN_refmodel.json   SMC-CA behind a reference model tuned towards the bang-bang bound
- scenarioN_planned.json    SMC-CA behind the planned reference (the nominal model's fastest turn)
- scenarioN_best.json       the recommended controller: SMC-CA with the disturbance observer behind
                            the planned reference with its governor (README, docs/robustness.md)
- scenario3_<law>.json      each other controller the registry marks ``compared``, behind the planned
                            reference (components/registry.py)
- campaigns/envelope-laws.json, uncertainty-laws.json: those controllers and the recommended one
                            compared in one file each (a factor with "components", docs/campaigns.md)
- campaigns/envelope-phases-best.json: the recommended controller's envelope at four phases of
                            the disturbance, the step after one disturbance period
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # the checkout's components/, for its registry
from components import registry  # noqa: E402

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
    "_planned": ("SMC-CA behind the planned reference: the fastest turn of the nominal model at the "
                 "predicted speed, with margins, planned at each new target", "SMC.fmu", "Allocator.fmu", {}),
    "_best": ("the recommended controller: SMC-CA with a disturbance observer on its nominal model "
              "(3 rad/s) behind the planned reference, whose governor slows the path's clock while the "
              "measured heading lags behind it, and a lag-compensating allocator", "SMC.fmu", "Allocator.fmu",
              # the compensated actuators give the allocated moment by the end of the step
              {"observer_bandwidth": 3.0, "T_act_hat": 0.01}),
}
# Allocator settings per variant: the recommended controller allocates the actuators' positions at
# the end of each step and commands what brings the lagged actuators there (docs/robustness.md).
ALLOCATORS = {"_best": {"lag_compensation": True}}
# Reference-model settings of the _refmodel and _planned variants (docs/results.md, docs/robustness.md).
REFERENCE_MODELS = {
    "_refmodel": {"use_reference_model": True, "wn": 2.0, "rate_max": 0.32, "accel_max": 0.25},
    "_planned": {"use_reference_model": True, "reference_model": "planned"},
    # Behind the lag-compensating allocator a turn that is all slew takes 0.9 of the actuators' slew
    # rate, one that holds the authority 0.95. A turn speeds up with all of the authority; one that is
    # all slew brakes with what leaves the design's disturbance, 1 N.m, in hand, one that holds the
    # authority with all of it ("The reserve per manoeuvre"); the governor slows the path's clock as
    # soon as the heading lags behind it (no deadband), so that the SMC turns no lag into rate before
    # the braking, whatever the disturbance's phase (docs/robustness.md, "The far half of the band").
    # The path stops 0.5 deg (at most 1 % of the turn) past the target, in the band, and comes back.
    # The feed-forward reads 0.04 s ahead, what the compensated actuators' step and rate limits leave
    # of their lag ("The lag-compensating allocator").
    "_best": {"use_reference_model": True, "reference_model": "planned", "authority_margin": 1.0,
              "disturbance_bound": 1.0, "disturbance_share_long": 0.0, "jerk_margin": 0.9,
              "jerk_margin_long": 0.95, "T_delta_hat": 0.04, "T_bow_hat": 0.04, "governor_gain": 10.0,
              "governor_deadband": 0.0, "stop_past_target": 0.00873, "stop_past_share": 0.01},
}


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
    # the measured heading to the reference: read only by the planned reference's governor, and
    # connected everywhere so that no run warns of an unconnected input
    ("plant.psi", "reference.psi"),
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
                            **REFERENCE_MODELS.get(variant, {})}},
            {"name": "controller", "fmu": f"../fmus/{controller}", "parameters": gains},
            {"name": "allocator", "fmu": f"../fmus/{allocator}", "parameters": ALLOCATORS.get(variant, {})},
            {"name": "plant", "fmu": "../fmus/Plant.fmu", "parameters": {"psi0": 0.0, "U0": 0.4}},
        ],
        "connections": [{"from": a, "to": b} for a, b in CONNECTIONS],
        "experiment": {"start": 0.0, "stop": 80.0, "step": 0.01},
        "algorithm": {"type": "gauss-seidel"},
        "output": {"mcap": f"runs/{name}.mcap"},
    }


# The study's campaigns (docs/robustness.md): one file per controller and campaign, so that every
# controller runs the same cases (same seed) and each result folder holds one controller.
CONTROLLERS = {"smc-ca": "", "smc-rudder": "_rudder", "pid-ca": "_pid", "smc-ca-refmodel": "_refmodel",
               "smc-ca-planned": "_planned", "best": "_best"}
ENVELOPE_SPEEDS = [0.2, 0.3, 0.4, 0.6, 0.8, 1.0, 1.2, 1.6]     # m/s
ENVELOPE_STEPS_DEG = [10, 20, 45, 90, 135, 170]
ENVELOPE_STOP_S = 60.0
ENVELOPE_STEP_TIME_S = 0.01  # the step comes after the first step, so that a reference model starts at 0
# Model error of the plant (the controller and allocator keep the nominal model): each factor
# scales one plant constant; m33 = I_z - N_rdot is scaled through I_z with N_rdot = -30 kept.
UNCERTAINTY_FACTORS = {
    "m33_scale": {"low": 0.7, "high": 1.3},
    "N_ur_scale": {"low": 0.7, "high": 1.3},
    "N_rr_scale": {"low": 0.7, "high": 1.3},
    "N_uud_scale": {"low": 0.7, "high": 1.3},
    "b0_scale": {"low": 0.7, "high": 1.3},
    "alpha_scale": {"low": 0.7, "high": 1.3},
    "A_d": {"low": 0.0, "high": 2.0, "label": "disturbance amplitude A_d", "unit": "N.m"},
    "T_d": {"low": 4.0, "high": 16.0, "label": "disturbance period T_d", "unit": "s"},
    "phase_d": {"low": 0.0, "high": 6.283185307179586, "label": "disturbance phase", "unit": "rad"},
}
UNCERTAINTY_SET = {
    "plant.I_z": "20 * m33_scale + 30 * (m33_scale - 1)",
    "plant.N_ur": "-7 * N_ur_scale",
    "plant.N_rr": "-49 * N_rr_scale",
    "plant.Nprime_delta": "0.00505 * N_uud_scale",
    "plant.b0": "14 * b0_scale",
    "plant.alpha": "4 * alpha_scale",
    "plant.A_d": "A_d",
    "plant.T_d": "T_d",
    "plant.phase_d": "phase_d",
}
UNCERTAINTY_BASE_POINTS = 128   # Saltelli: 128 (9 + 2) = 1408 cases per controller


# The margin chart: the uncertainty box grown in five levels g, each scale's half-width 0.3 + 0.2 g
# (so +-30 % to +-50 %) and the disturbance's amplitude up to 2 + 2 g N.m (2 to 4); each case draws a
# point of the unit box (u in [-1, 1], a in [0, 1]) and the level scales it.
MARGIN_GROWTH = [0.0, 0.25, 0.5, 0.75, 1.0]
MARGIN_CASES = 250   # a Latin hypercube: 50 cases per level
MARGIN_SCALES = {"m33": "plant.I_z", "N_ur": "plant.N_ur", "N_rr": "plant.N_rr", "N_uud": "plant.Nprime_delta",
                 "b0": "plant.b0", "alpha": "plant.alpha"}
MARGIN_CONTROLLERS = ("smc-ca", "best")


def margin(controller: str) -> dict:
    width = "(0.3 + 0.2 * growth)"
    scale = {name: f"(1 + {width} * u_{name})" for name in MARGIN_SCALES}
    return {
        "name": f"margin-{controller}",
        "description": "The uncertainty box grown: the six plant scales +-(30 + 20 g) %, A_d up to (2 + 2 g) N.m, "
                       "g in 0..1; where the first failures appear (docs/robustness.md, the margin chart).",
        "system": f"../scenario3{CONTROLLERS[controller]}.json",
        "factors": {"growth": {"values": MARGIN_GROWTH},
                    **{f"u_{name}": {"low": -1.0, "high": 1.0} for name in MARGIN_SCALES},
                    "a_d": {"low": 0.0, "high": 1.0},
                    "T_d": {"low": 4.0, "high": 16.0, "label": "disturbance period T_d", "unit": "s"},
                    "phase_d": {"low": 0.0, "high": 6.283185307179586, "label": "disturbance phase", "unit": "rad"}},
        "set": {"plant.I_z": f"20 * {scale['m33']} + 30 * ({scale['m33']} - 1)",
                "plant.N_ur": f"-7 * {scale['N_ur']}", "plant.N_rr": f"-49 * {scale['N_rr']}",
                "plant.Nprime_delta": f"0.00505 * {scale['N_uud']}", "plant.b0": f"14 * {scale['b0']}",
                "plant.alpha": f"4 * {scale['alpha']}", "plant.A_d": "(2 + 2 * growth) * a_d", "plant.T_d": "T_d",
                "plant.phase_d": "phase_d"},
        "design": {"type": "lhs", "samples": MARGIN_CASES, "seed": 11},
        "metrics": [{"name": "first", "kind": "auv.heading_step", "before": 30.0},
                    {"name": "turn", "kind": "auv.heading_step", "after": 30.0}],
        "keep_logs": "none",
    }


def envelope(controller: str) -> dict:
    return {
        "name": f"envelope-{controller}",
        "description": "The speed envelope: one heading step from rest at constant speed, with the "
                       "scenarios' disturbance (1 N.m, 8 s); docs/robustness.md.",
        "system": f"../scenario1{CONTROLLERS[controller]}.json",
        "stop_time": ENVELOPE_STOP_S,
        "factors": {"U": {"values": ENVELOPE_SPEEDS, "label": "speed U", "unit": "m/s"},
                    "step_deg": {"values": ENVELOPE_STEPS_DEG, "label": "heading step", "unit": "deg"}},
        "set": {"plant.U0": "U", "reference.speed_table": "0 {U}", "reference.heading_table_deg": f"0 0; {ENVELOPE_STEP_TIME_S} {{step_deg}}"},
        "design": {"type": "grid"},
        "metrics": [{"name": "step", "kind": "auv.heading_step", "after": ENVELOPE_STEP_TIME_S}],
        "keep_logs": "failed",
    }


CALM_CONTROLLERS = ("smc-ca", "smc-ca-planned", "best")


def envelope_calm(controller: str) -> dict:
    """The envelope without the disturbance (A_d = 0), against the calm bound."""
    doc = envelope(controller)
    doc.update(name=f"envelope-calm-{controller}",
               description="The speed envelope without the disturbance: one heading step from rest at constant "
                           "speed, A_d = 0; docs/robustness.md.",
               set={**doc["set"], "plant.A_d": "0"})
    return doc


# The envelope at four phases of the disturbance. The envelope's own disturbance is zero at its step
# and the observer has seen nothing there; here the step comes one disturbance period (8 s) in, so
# that the observer has settled, and at phase 0 the step meets the disturbance as the envelope's
# does. Each cell's bound is the calm one, which knows no phase.
PHASES_RAD = [0.0, math.pi / 2, math.pi, 3 * math.pi / 2]
PHASES_STEP_TIME_S = 8.01
PHASES_CONTROLLERS = ("best",)


def envelope_phases(controller: str) -> dict:
    doc = envelope(controller)
    doc.update(name=f"envelope-phases-{controller}",
               description="The speed envelope at four phases of the scenarios' disturbance (1 N.m, 8 s), the step "
                           f"{PHASES_STEP_TIME_S:g} s in, after the observer has seen a whole disturbance period; "
                           "docs/robustness.md.",
               factors={**doc["factors"], "phase_d": {"values": PHASES_RAD, "label": "disturbance phase", "unit": "rad"}},
               set={**doc["set"], "plant.phase_d": "phase_d",
                    "reference.heading_table_deg": f"0 0; {PHASES_STEP_TIME_S} {{step_deg}}"},
               metrics=[{"name": "step", "kind": "auv.heading_step", "after": PHASES_STEP_TIME_S}])
    return doc


def uncertainty(controller: str) -> dict:
    return {
        "name": f"uncertainty-{controller}",
        "description": "Model uncertainty on scenario 3's profile: plant constants scaled by U[0.7, 1.3], "
                       "the disturbance's amplitude, period and phase drawn; docs/robustness.md.",
        "system": f"../scenario3{CONTROLLERS[controller]}.json",
        "factors": UNCERTAINTY_FACTORS,
        "set": UNCERTAINTY_SET,
        "design": {"type": "saltelli", "samples": UNCERTAINTY_BASE_POINTS, "seed": 7},
        "metrics": [{"name": "first", "kind": "auv.heading_step", "before": 30.0},
                    {"name": "turn", "kind": "auv.heading_step", "after": 30.0}],
        "keep_logs": "failed",
    }


# The laws compared (docs/robustness.md, "Laws compared"): each controller the registry marks
# compared, with the QP allocator behind the planned reference, and the recommended controller.
LAWS_UNCERTAINTY_BASE_POINTS = 32  # Saltelli, crossed with the law: 32 (9 + 2) = 352 plants for every law


def law_levels() -> dict:
    suffix = registry.BY_NAME["Allocator"].label
    levels = {f"{e.name}{suffix}": {"controller": {"fmu": f"../../fmus/{e.name}.fmu"}}
              for e in registry.FMUS if e.role == "controller" and e.compared}
    planned = REFERENCE_MODELS["_planned"]
    levels["Recommended"] = {
        "controller": {"fmu": "../../fmus/SMC.fmu", "parameters": VARIANTS["_best"][3]},
        "reference": {"fmu": "../../fmus/Reference.fmu",
                      "parameters": {k: v for k, v in REFERENCE_MODELS["_best"].items() if planned.get(k) != v}},
        "allocator": {"fmu": "../../fmus/Allocator.fmu", "parameters": ALLOCATORS["_best"]}}
    return levels


def compared_scenario(entry) -> dict:
    """Scenario 3 with ``entry``'s controller behind the planned reference."""
    doc = system(3, "_planned")
    doc["name"] = f"scenario3_{entry.module_name}"
    doc["description"] = (f"Scenario 3 ({SCENARIOS[3][0]}); {entry.name}{registry.BY_NAME['Allocator'].label}: "
                          f"{entry.name} with QP control allocation, behind the planned reference.")
    controller = next(c for c in doc["components"] if c["name"] == "controller")
    controller["fmu"], controller["parameters"] = f"../fmus/{entry.name}.fmu", {}
    doc["output"] = {"mcap": f"runs/{doc['name']}.mcap"}
    return doc


def laws_envelope() -> dict:
    doc = envelope("smc-ca-planned")
    doc.update(name="envelope-laws",
               description="The heading laws compared over the speed envelope in one campaign, each behind the planned "
                           "reference, and the recommended controller (observer, governed plan); docs/robustness.md.",
               factors={"law": {"components": law_levels(), "label": "controller"}, **doc["factors"]})
    return doc


def laws_uncertainty() -> dict:
    doc = uncertainty("smc-ca-planned")
    doc.update(name="uncertainty-laws",
               description="The heading laws under the same model errors (paired draws), each behind the planned "
                           "reference, and the recommended controller; scenario 3's profile, the Monte Carlo box of "
                           "docs/robustness.md, a Saltelli design crossed with the law.",
               factors={"law": {"components": law_levels(), "label": "controller"}, **doc["factors"]},
               design={"type": "saltelli", "samples": LAWS_UNCERTAINTY_BASE_POINTS, "seed": 7, "cross": ["law"]})
    return doc


def files() -> dict[str, str]:
    out = {}
    for n in SCENARIOS:
        for variant in ("", "_rudder", "_pid", "_refmodel", "_planned", "_best"):
            out[f"scenario{n}{variant}.json"] = json.dumps(system(n, variant), indent=2) + "\n"
    for variant in ("_paper_gains",):
        out[f"scenario3{variant}.json"] = json.dumps(system(3, variant), indent=2) + "\n"
    for controller in CONTROLLERS:
        out[f"campaigns/envelope-{controller}.json"] = json.dumps(envelope(controller), indent=2) + "\n"
        out[f"campaigns/uncertainty-{controller}.json"] = json.dumps(uncertainty(controller), indent=2) + "\n"
    for controller in CALM_CONTROLLERS:
        out[f"campaigns/envelope-calm-{controller}.json"] = json.dumps(envelope_calm(controller), indent=2) + "\n"
    for controller in PHASES_CONTROLLERS:
        out[f"campaigns/envelope-phases-{controller}.json"] = json.dumps(envelope_phases(controller), indent=2) + "\n"
    for controller in MARGIN_CONTROLLERS:
        out[f"campaigns/margin-{controller}.json"] = json.dumps(margin(controller), indent=2) + "\n"
    for entry in registry.FMUS:
        if entry.role == "controller" and entry.compared and entry.name != "SMC":  # (SMC's: scenario3_planned)
            out[f"scenario3_{entry.module_name}.json"] = json.dumps(compared_scenario(entry), indent=2) + "\n"
    out["campaigns/envelope-laws.json"] = json.dumps(laws_envelope(), indent=2) + "\n"
    out["campaigns/uncertainty-laws.json"] = json.dumps(laws_uncertainty(), indent=2) + "\n"
    return out


if __name__ == "__main__":
    for name, text in files().items():
        (HERE / name).write_text(text)
        print(f"wrote ssp/{name}")

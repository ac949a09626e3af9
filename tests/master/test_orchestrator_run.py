"""End to end: scenario3 through `orchestrator run`, read back from the MCAP log alone."""
from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest
from fmpy import read_model_description
from mcap.reader import make_reader

from fmu_harness import FMU_DIR, ROOT
from orchestrator.cli import main
from orchestrator.records.logs import info, read_channels

SCENARIO3 = ROOT / "ssp" / "scenario3.json"
N_UUD = 0.5 * 1026.0 * 1.8 ** 3 * 0.00505
B0, ALPHA = 14.0, 4.0


def run(*args) -> int:
    return main(["run", *map(str, args), "-q"])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    out = {}
    for label, extra in (("gs", []), ("gs_again", []), ("jacobi", ["--algorithm", "jacobi"])):
        path = d / f"{label}.mcap"
        assert run(SCENARIO3, "-o", path, *extra) == 0
        out[label] = path
    return out


def arrays(path):
    return {topic: {k: np.array(v) for k, v in cols.items()} for topic, cols in read_channels(path).items()}


def test_log_reads_back_with_crcs_and_holds_every_step_of_every_component(runs):
    with open(runs["gs"], "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        counts = {}
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
    for topic in ("/reference", "/controller", "/allocator", "/plant"):
        assert counts[topic] == 8001  # t = 0 and the 8000 steps
    d = arrays(runs["gs"])
    assert np.allclose(np.diff(d["/plant"]["t"]), 0.01)
    # every variable of every component, not only the connected ones
    assert {"psi", "r", "U", "delta", "u_bow", "tau_act", "tau_dist", "b_rudder", "delta_cmd", "fmi_status"} <= set(d["/plant"])
    assert {"tau_c", "s", "e", "tau_eq", "tau_sw", "K_eff", "psi", "psi_d"} <= set(d["/controller"])


def test_schemas_carry_units_and_descriptions(runs):
    with open(runs["gs"], "rb") as f:
        summary = make_reader(f).get_summary()
    schema = next(s for s in summary.schemas.values() if s.name == "cosim.plant")
    props = json.loads(schema.data)["properties"]
    assert props["psi"]["unit"] == "rad" and props["psi"]["type"] == "number"
    assert props["tau_act"]["unit"] == "N.m" and props["psi"]["description"]
    topics = {c.topic for c in summary.channels.values()}
    assert {"/plant", "/controller", "/allocator", "/reference", "/log"} <= topics


def test_metadata_identifies_the_system_and_every_fmu(runs):
    meta = info(runs["gs"])["metadata"]
    assert meta["run"]["system_sha256"] == hashlib.sha256(SCENARIO3.read_bytes()).hexdigest()
    assert meta["run"]["algorithm"] == "gauss-seidel" and float(meta["run"]["step"]) == 0.01
    for comp, fmu in (("plant", "Plant"), ("controller", "SMC"), ("allocator", "Allocator")):
        path = FMU_DIR / f"{fmu}.fmu"
        assert meta[f"fmu/{comp}"]["guid"] == read_model_description(str(path)).guid
        assert meta[f"fmu/{comp}"]["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert float(meta["parameters/controller"]["lambda"]) == 1.0
    assert float(meta["parameters/plant"]["m33"]) == pytest.approx(50.0)
    assert "fmpy" in " ".join(meta["run"])
    assert info(runs["gs"])["attachments"] == ["scenario3.json"]


def test_heading_reaches_the_reference_before_and_after_the_turn(runs):
    d = arrays(runs["gs"])
    t, psi, psi_d = d["/plant"]["t"], d["/plant"]["psi"], d["/reference"]["psi_d"]
    err = np.degrees(np.abs(psi - psi_d))
    assert np.all(err[(t > 20) & (t < 30)] < 1.0)
    assert np.all(err[t > 45] < 1.0)
    assert math.degrees(psi[-1]) == pytest.approx(-60.0, abs=1.0)


def test_actuator_moment_is_the_effectiveness_sum_at_every_step(runs):
    p = arrays(runs["gs"])["/plant"]
    expected = N_UUD * p["U"] ** 2 * p["delta"] + B0 * np.exp(-ALPHA * p["U"] ** 2) * p["u_bow"]
    assert np.max(np.abs(p["tau_act"] - expected)) < 1e-9


def test_limits_hold_at_every_step(runs):
    p = arrays(runs["gs"])["/plant"]
    assert np.max(np.abs(p["delta"])) <= math.radians(30) + 1e-12
    assert np.max(np.abs(p["u_bow"])) <= 1.0 + 1e-12
    assert np.max(np.abs(np.diff(p["delta"]))) <= math.radians(60) * 0.01 * (1 + 1e-9)


def test_jacobi_differs_from_gauss_seidel_only_by_the_extra_step_delays(runs):
    # Under Jacobi, three inputs see a value one step older than under Gauss-Seidel (the order is
    # reference, controller, allocator, plant): psi_d at the controller, tau_c at the allocator,
    # the commands at the plant. A delay of n steps changes the heading by about n h max|r|.
    gs, jac = arrays(runs["gs"])["/plant"], arrays(runs["jacobi"])["/plant"]
    diff = np.max(np.abs(gs["psi"] - jac["psi"]))
    bound = 3 * 0.01 * np.max(np.abs(gs["r"]))
    assert 0.0 < diff <= bound
    assert np.max(np.abs(jac["psi"][-500:] - gs["psi"][-500:])) < math.radians(0.1)


def test_two_runs_of_the_same_file_give_identical_payloads(runs):
    def payloads(path):
        with open(path, "rb") as f:
            return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages(log_time_order=True)]
    assert payloads(runs["gs"]) == payloads(runs["gs_again"])


def test_command_line_overrides_are_applied_and_recorded(tmp_path):
    out = tmp_path / "short.mcap"
    assert run(SCENARIO3, "-o", out, "--stop-time", "2", "--step", "0.02", "--set", "controller.lambda=2.5",
               "--set", "plant.A_d=0") == 0
    d = arrays(out)
    assert len(d["/plant"]["t"]) == 101 and d["/plant"]["t"][-1] == pytest.approx(2.0)
    assert np.all(d["/plant"]["tau_dist"] == 0.0)
    meta = info(out)["metadata"]
    assert float(meta["parameters/controller"]["lambda"]) == 2.5
    assert json.loads(meta["run"]["overrides"])["set"] == {"controller.lambda": 2.5, "plant.A_d": 0}


def test_events_override_an_input_from_their_time_on(tmp_path):
    doc = json.loads(SCENARIO3.read_text())
    for comp in doc["components"]:
        comp["fmu"] = str(FMU_DIR / comp["fmu"].split("/")[-1])
    doc["experiment"]["stop"] = 3.0
    doc["events"] = [{"set": "plant.delta_cmd", "at": 1.0, "value": 0.2}]
    path = tmp_path / "stuck.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "stuck.mcap"
    assert run(path, "-o", out) == 0
    p = arrays(out)["/plant"]
    assert np.all(p["delta_cmd"][p["t"] >= 1.0 + 1e-9] == 0.2)
    assert not np.all(p["delta_cmd"][p["t"] < 1.0] == 0.2)

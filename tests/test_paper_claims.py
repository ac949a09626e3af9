"""The paper's claims (with physics.md's numbers) as tests on real runs, read from the MCAP logs."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_harness import ROOT
from orchestrator.cli import main
from orchestrator.mcap_tools import read_channels
from orchestrator.metrics import run_metrics

NAMES = ("scenario1", "scenario1_pid", "scenario2", "scenario2_rudder", "scenario3", "scenario3_rudder",
         "scenario3_refmodel")
S2_STEPS = [(5.0, 20.0), (20.0, 35.0), (35.0, 50.0), (50.0, 65.0), (65.0, 80.0)]


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("claims")
    out = {}
    for name in NAMES:
        out[name] = d / f"{name}.mcap"
        assert main(["run", str(ROOT / "ssp" / f"{name}.json"), "-o", str(out[name]), "-q"]) == 0
    return out


def test_s1_smc_ca_settles_in_about_5_s_without_overshoot_or_steady_error(logs):
    m = run_metrics(logs["scenario1"])
    assert m.settling_1deg_s <= 5.5
    assert m.overshoot_pct <= 2.0
    assert abs(m.steady_mean_deg) < 0.1


def test_s1_pid_oscillates_by_about_4_deg(logs):
    assert run_metrics(logs["scenario1_pid"]).steady_p2p_deg >= 3.0


def test_s1_bow_thruster_dominates_at_low_speed_and_fades_after_the_speed_doubles(logs):
    assert run_metrics(logs["scenario1"], (10.0, 40.0)).bow_share_before >= 0.9
    assert run_metrics(logs["scenario1"], (50.0, 80.0)).bow_share_after <= 0.1


def test_s2_smc_ca_overshoot_stays_within_the_disturbance_ripple_at_every_step(logs):
    for window in S2_STEPS:
        assert run_metrics(logs["scenario2"], window).overshoot_pct <= 8.0, window


def test_s2_rudder_only_sits_at_its_limit(logs):
    assert run_metrics(logs["scenario2_rudder"]).sat_rudder >= 0.2


def test_s3_both_actuators_saturate_together_within_3_s_of_the_turn(logs):
    p = {k: np.asarray(v) for k, v in read_channels(logs["scenario3"], ["/plant"])["/plant"].items()}
    turn = (p["t"] >= 30.0) & (p["t"] <= 33.0)
    assert np.any(turn & (p["delta"] <= math.radians(-29.0)) & (p["u_bow"] <= -0.9))


def test_s3_settles_within_10_s_and_the_rudder_alone_takes_1_3_times_as_long(logs):
    ca = run_metrics(logs["scenario3"], (30.0, 80.0))
    rudder = run_metrics(logs["scenario3_rudder"], (30.0, 80.0))
    assert ca.settling_1deg_s <= 10.0
    assert rudder.settling_1deg_s >= 1.3 * ca.settling_1deg_s


def test_s3_with_the_reference_model_approaches_the_bang_bang_bound_without_chattering(logs):
    ca = run_metrics(logs["scenario3"], (30.0, 80.0))
    ref = run_metrics(logs["scenario3_refmodel"], (30.0, 80.0))
    bound = 2 * math.sqrt(50.0 * math.radians(90) / (15.1 * 0.16 * math.radians(30) + 14 * math.exp(-0.64)))
    assert bound == pytest.approx(6.0, abs=0.05)
    assert bound <= ref.settling_1deg_s < 0.8 * ca.settling_1deg_s
    assert ref.overshoot_pct <= 2.0
    assert ref.tv_rudder <= 1.2 * ca.tv_rudder and ref.tv_bow <= 1.2 * ca.tv_bow


def test_metrics_and_plot_commands(logs, tmp_path, capsys):
    import json

    assert main(["metrics", str(logs["scenario3"]), "--window", "30:80", "--json"]) == 0
    [m] = json.loads(capsys.readouterr().out)
    assert m["controller"] == "SMC-CA" and m["settling_1deg_s"] < 10.0
    assert main(["metrics", str(logs["scenario1"]), str(logs["scenario1_pid"])]) == 0
    out = capsys.readouterr().out
    assert out.startswith("| metric | SMC-CA | PID-CA |")
    assert main(["plot", str(logs["scenario1"]), str(logs["scenario1_pid"]), "-o", str(tmp_path)]) == 0
    for kind in ("heading", "error", "actuators", "sliding"):
        assert (tmp_path / f"scenario1_{kind}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_metrics_of_a_file_that_is_not_a_log_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file")
    assert main(["metrics", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"error: {bad}: cannot read the log" in err and "Traceback" not in err
    assert main(["metrics", str(bad), "--window", "5"]) == 2
    assert "START:END" in capsys.readouterr().err

"""The paper's claims (auv_study/paper.py, with the tolerances of docs/results.md) as tests on
real runs, read from the MCAP logs."""
from __future__ import annotations

import math

import numpy as np
import pytest

import orchestrator
from auv_study import paper
from auv_study.__main__ import main
from auv_study.metrics import run_metrics
from fmu_harness import ROOT
from orchestrator.records.logs import read_channels

NAMES = ("scenario1", "scenario1_pid", "scenario2", "scenario2_rudder", "scenario3", "scenario3_rudder",
         "scenario3_refmodel")


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("claims")
    out = {}
    for name in NAMES:
        out[name] = d / f"{name}.mcap"
        result = orchestrator.simulate(ROOT / "ssp" / f"{name}.json", output=out[name], record=None)
        assert result.completed, result.reason
    return out


def test_s1_smc_ca_settles_in_about_5_s_without_overshoot_or_steady_error(logs):
    m = run_metrics(logs["scenario1"])
    assert m.settling_1deg_s <= paper.S1_SETTLING_MAX_S
    assert m.overshoot_pct <= paper.NO_OVERSHOOT_MAX_PCT
    assert abs(m.steady_mean_deg) < paper.S1_STEADY_MEAN_MAX_DEG


def test_s1_pid_oscillates_by_about_4_deg(logs):
    assert run_metrics(logs["scenario1_pid"]).steady_p2p_deg >= paper.S1_PID_RIPPLE_MIN_DEG


def test_s1_bow_thruster_dominates_at_low_speed_and_fades_after_the_speed_doubles(logs):
    assert run_metrics(logs["scenario1"], paper.S1_WINDOW_LOW_SPEED).bow_share_before >= paper.BOW_SHARE_LOW_SPEED_MIN
    assert run_metrics(logs["scenario1"], paper.S1_WINDOW_HIGH_SPEED).bow_share_after <= paper.BOW_SHARE_HIGH_SPEED_MAX


def test_s2_smc_ca_overshoot_stays_within_the_disturbance_ripple_at_every_step(logs):
    for window in paper.S2_STEPS:
        assert run_metrics(logs["scenario2"], window).overshoot_pct <= paper.S2_OVERSHOOT_MAX_PCT, window


def test_s2_rudder_only_sits_at_its_limit(logs):
    assert run_metrics(logs["scenario2_rudder"]).sat_rudder >= paper.S2_RUDDER_SATURATED_MIN


def test_s3_both_actuators_saturate_together_within_3_s_of_the_turn(logs):
    p = {k: np.asarray(v) for k, v in read_channels(logs["scenario3"], ["/plant"])["/plant"].items()}
    a, b = paper.S3_SATURATION_WINDOW
    turn = (p["t"] >= a) & (p["t"] <= b)
    assert np.any(turn & (p["delta"] <= math.radians(paper.S3_SATURATED_RUDDER_DEG))
                  & (p["u_bow"] <= paper.S3_SATURATED_BOW))


def test_s3_settles_within_10_s_and_the_rudder_alone_takes_1_3_times_as_long(logs):
    ca = run_metrics(logs["scenario3"], paper.WINDOWS["scenario3"])
    rudder = run_metrics(logs["scenario3_rudder"], paper.WINDOWS["scenario3"])
    assert ca.settling_1deg_s <= paper.S3_SETTLING_MAX_S
    assert rudder.settling_1deg_s >= paper.S3_RUDDER_SLOWER_FACTOR * ca.settling_1deg_s


def test_s3_with_the_reference_model_approaches_the_bang_bang_bound_without_chattering(logs):
    ca = run_metrics(logs["scenario3"], paper.WINDOWS["scenario3"])
    ref = run_metrics(logs["scenario3_refmodel"], paper.WINDOWS["scenario3"])
    # the bang-bang time of the nominal model (components.models.physics), the paper's "about 6 s"
    from components.models.physics import VehicleModel, bang_bang_time
    v = VehicleModel()
    bound = bang_bang_time(v.m33, math.radians(90), v.tau_max(0.4))
    assert bound == pytest.approx(6.0, abs=0.05)
    assert math.isfinite(ref.settling_1deg_s) and math.isfinite(ca.settling_1deg_s)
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

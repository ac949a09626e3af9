"""Watching and steering a run (issue 32): real-time pacing against the wall clock, tunable gains
set between steps, the live Foxglove WebSocket server checked with a client nobody here wrote."""
from __future__ import annotations

import time

import numpy as np
import pytest

from fmu_harness import ROOT, FmuUnderTest, fmu_path
import orchestrator
from orchestrator import Observer

SCENARIO1 = ROOT / "ssp" / "scenario1.json"


class WallClock(Observer):
    """When each step's values were out (before the pacer waits for the next deadline)."""

    def __init__(self):
        self.walls, self.times = [], []

    def stepped(self, k, t):
        self.walls.append(time.monotonic())
        self.times.append(t)


@pytest.mark.parametrize("factor, stop, tolerance", [(1.0, 20.0, 0.01), (5.0, 20.0, 0.02)])
def test_a_paced_run_takes_its_simulated_time_over_the_factor_and_does_not_drift(factor, stop, tolerance):
    clock = WallClock()
    result = orchestrator.simulate(SCENARIO1, stop_time=stop, record=None, realtime=factor, observers=[clock])
    assert result.completed, result.reason
    loop = result.timings["loop"]  # the master's own perf_counter, not the pacer's clock
    assert abs(loop - stop / factor) <= tolerance * stop / factor, loop
    # Each step's values come out after the previous step's deadline and within a few ms of it,
    # at the end of the run as at its start: the schedule is absolute, not step by step.
    walls, times = np.array(clock.walls), np.array(clock.times)
    late = walls[1:] - (walls[0] + (times[:-1] - times[0]) / factor)
    assert late.min() >= -1e-4, late.min()
    # within a few ms: 95 % of the steps; on a shared 2-core host 1 % of them meet scheduling delays
    # of 5-10 ms (p99 6.3 ms in one fresh-clone CI run), so the tail is held to two steps' time
    assert np.percentile(late, 95) < 0.005, np.percentile(late, 95)
    assert np.percentile(late, 99) < 0.02, np.percentile(late, 99)
    assert abs(np.median(late[-200:]) - np.median(late[:200])) < 0.002  # no drift
    assert result.realtime["kept_up"] and abs(result.realtime["achieved"] - factor) < tolerance * factor


def test_a_run_too_slow_for_its_factor_says_so_once_with_the_measured_factor():
    result = orchestrator.simulate(SCENARIO1, stop_time=30.0, step=0.001, record=None, realtime=500.0)
    assert result.completed, result.reason
    said = [text for _, component, _, text in result.log if "cannot keep up" in text]
    assert len(said) == 1, said
    measured = float(said[0].split(": ")[2].split("x")[0])
    whole = result.simulated / result.timings["loop"]  # independent: simulated over the loop's wall time
    assert measured < 0.98 * 500 and 0.5 * whole < measured < 2.0 * whole, (measured, whole)
    assert not result.realtime["kept_up"] and abs(result.realtime["achieved"] - whole) < 0.1 * whole


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), True, "fast"])
def test_a_real_time_factor_that_is_not_a_positive_number_is_refused_by_name(bad):
    with pytest.raises(orchestrator.InvalidSystem) as err:
        orchestrator.simulate(SCENARIO1, stop_time=1.0, record=None, realtime=bad)
    assert "realtime" in str(err.value) and "factor > 0" in str(err.value)


def test_a_tunable_gain_set_between_steps_changes_the_law_from_the_next_step():
    """The SMC FMU with K_factor set to 0.7 after 50 steps against the plain controller retuned at
    the same step: equal outputs at every step (a fixed parameter stays refused in step mode)."""
    from components.models.physics import VehicleModel
    from components.models.smc import SlidingModeController, SMCParameters
    fmu = FmuUnderTest(fmu_path("SMC")).initialize()
    plain = SlidingModeController(SMCParameters(model=VehicleModel()))
    h = 0.01
    inputs = dict(psi=0.1, r=0.02, U=0.5, psi_d=0.6, psi_d_dot=0.0, psi_d_ddot=0.0)
    try:
        for k in range(100):
            if k == 50:
                fmu.set(K_factor=0.7)
                plain.retune(K_factor=0.7)
            fmu.step(h, **inputs)
            expected = plain.compute(inputs["psi"], inputs["r"], inputs["U"], inputs["psi_d"], 0.0, 0.0, h)
            assert fmu.get("tau_c") == expected.tau_c and fmu.get("K_eff") == expected.K_eff, k
        assert fmu.get("K_eff") == pytest.approx(0.7 * VehicleModel().tau_max(0.5), rel=1e-12)
        with pytest.raises(Exception):
            fmu.set(m33_hat=30.0)  # fixed: refused in step mode, as FMI 2.0 says
    finally:
        fmu.close()


def test_a_tunable_gain_out_of_its_range_refuses_the_next_step_by_name():
    fmu = FmuUnderTest(fmu_path("PID")).initialize()
    try:
        fmu.step(0.01, psi=0.0, r=0.0, U=0.5, psi_d=0.1, psi_d_dot=0.0, psi_d_ddot=0.0)
        fmu.set(Kp=-2.0)
        with pytest.raises(Exception):
            fmu.step(0.01)
        assert any("Kp" in text and "-2.0" in text and ">= 0" in text for _, text in fmu.messages), fmu.messages
    finally:
        fmu.close()


def _cli(*args):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "orchestrator", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


@pytest.mark.parametrize("value", ["0", "-2", "nan", "inf", "fast"])
def test_the_cli_refuses_a_real_time_factor_that_is_not_positive_naming_the_option(value):
    run = _cli("run", SCENARIO1, "--stop-time", "1", "--realtime", value)
    assert run.returncode == 2 and "argument --realtime" in run.stderr and "Traceback" not in run.stderr, run.stderr


def test_the_cli_summary_gives_the_factor_asked_and_achieved(tmp_path):
    # 2 s of wall time: one 10 ms scheduling delay at the last step is 0.5 % of it (at 0.5 s it was
    # 2 %, and a fresh-clone CI run measured 3.918x)
    run = _cli("run", SCENARIO1, "--stop-time", "8", "--realtime", "4", "-o", tmp_path / "s.mcap", "-q")
    assert run.returncode == 0, run.stderr
    achieved = float(run.stdout.split("paced at 4x, achieved ")[1].split("x")[0])
    assert abs(achieved - 4.0) < 0.08 and "could not keep up" not in run.stdout, run.stdout


class _Steps:
    steps = 20  # 0.2 s at real time, shorter than the pacer's 2 s window: judged over the whole run


@pytest.mark.parametrize("delay, slow", [(0.008, False), (0.15, True)])
def test_a_short_run_late_only_by_a_scheduling_delay_at_its_end_still_kept_up(delay, slow):
    """A delay before the last step: 8 ms is the host's jitter (4 % of the run, so a whole-run
    factor alone would call it slow) and the run kept up; 150 ms is a run that fell behind, said
    once, its factor 0.2 s simulated over 0.2 + 0.15 s of wall time."""
    from orchestrator.master.pacing import Pacer
    said = []
    pacer = Pacer(1.0, say=said.append)
    pacer.started(_Steps())
    for k in range(_Steps.steps + 1):
        if k == _Steps.steps:
            time.sleep(0.01 + delay)  # the step's own 10 ms, then the delay past its deadline
        pacer.stepped(k, 0.01 * k)
    assert len(said) == int(slow), said
    assert pacer.achieved() == pytest.approx(0.2 / (0.2 + delay), rel=0.02)


# --- the live server, with a client nobody here wrote -------------------------------------------
@pytest.fixture(scope="session")
def ws_client(tmp_path_factory):
    """node with the @foxglove/ws-protocol package's client (and the ws package it runs on),
    installed from the npm registry once per session."""
    import os
    import shutil
    import subprocess
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.skip("node and npm are not installed here: the live server's test needs them for "
                    "@foxglove/ws-protocol's client")
    folder = tmp_path_factory.mktemp("ws-client")
    done = subprocess.run([npm, "install", "--no-audit", "--no-fund", "--silent", "@foxglove/ws-protocol@0.8.0",
                           "ws@8"], cwd=folder, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    env = {**os.environ, "NODE_PATH": str(folder / "node_modules")}
    return [node, str(ROOT / "tests" / "hosts" / "live_client.js")], env


def _live_run(tmp_path, ws_client, stop=10.0, factor=2.0, set_at=3.0, name="controller.K_factor", value=0.9,
              topics="/plant,/controller,/vehicle/tf"):
    """scenario 3 run live and paced, the client connected; the run's and the client's outputs."""
    import json
    import subprocess
    import sys
    log = tmp_path / "live.mcap"
    run = subprocess.Popen([sys.executable, "-m", "orchestrator", "run", str(ROOT / "ssp" / "scenario3.json"),
                            "--stop-time", str(stop), "--realtime", str(factor), "--live", "0", "-o", str(log)],
                           cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    said = []
    try:
        for line in run.stderr:
            said.append(line)
            if line.startswith("live: ws://"):
                url = line.split()[1]
                break
        else:
            pytest.fail("the run printed no live address: " + "".join(said))
        command, env = ws_client
        client = subprocess.run([*command, url, topics, str(int(set_at * 1e9)), name, str(value)],
                                capture_output=True, text=True, timeout=120, env=env)
        out, err = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
    lines = [json.loads(line) for line in client.stdout.splitlines() if line.startswith("{")]
    return {"returncode": run.returncode, "stdout": out, "stderr": "".join(said) + err, "client": lines,
            "client_stderr": client.stderr, "log": log}


def _mcap_messages(path, topics):
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        return {(c.topic, m.log_time): m.data for _, c, m in make_reader(f).iter_messages(topics=topics)}


def test_a_live_client_receives_the_log_s_messages_and_steers_a_gain_that_replays(tmp_path, ws_client):
    import base64
    import json
    from orchestrator import SteeringReplay
    from orchestrator.records.logs import read_channels
    live = _live_run(tmp_path, ws_client)
    assert live["returncode"] == 0, live["stderr"]
    received = [m for m in live["client"] if "topic" in m]
    # message for message: what the client got is the file's, byte for byte, at the same log time
    logged = _mcap_messages(live["log"], ["/plant", "/controller", "/vehicle/tf"])
    assert len(received) > 600, len(received)
    for m in received:
        assert logged[(m["topic"], int(m["t"]))] == base64.b64decode(m["data"]), m
    assert {m["topic"] for m in received} == {"/plant", "/controller", "/vehicle/tf"}
    assert {m["subscribed"]: m["schemaName"] for m in live["client"] if "subscribed" in m}["/vehicle/tf"] \
        == "foxglove.FrameTransform"
    # the gain set by the client: applied at the next step, on /steering, and a replay equals the run
    sent_after = int(next(m["sent_after"] for m in live["client"] if "sent_after" in m))
    steering = read_channels(live["log"], ["/steering"])["/steering"]
    assert steering["target"] == ["controller.K_factor"] and steering["value"] == [0.9], steering
    applied = steering["t"][0]
    # the client saw the values at sent_after; the step from there on, or a later one, has the gain
    assert sent_after / 1e9 <= applied <= sent_after / 1e9 + 0.5, (sent_after, applied)
    replay = orchestrator.simulate(ROOT / "ssp" / "scenario3.json", stop_time=10.0, record=["plant.psi"],
                                   manipulators=[SteeringReplay.from_mcap(live["log"])])
    plain = orchestrator.simulate(ROOT / "ssp" / "scenario3.json", stop_time=10.0, record=["plant.psi"])
    steered = np.array(read_channels(live["log"], ["/plant"])["/plant"]["psi"])
    assert np.array_equal(replay["plant.psi"], steered)
    by_cli = _cli("run", ROOT / "ssp" / "scenario3.json", "--stop-time", "10", "--replay-steering", live["log"],
                  "-o", tmp_path / "replay.csv", "-q")
    assert by_cli.returncode == 0, by_cli.stderr
    import pandas as pd
    assert np.array_equal(pd.read_csv(tmp_path / "replay.csv")["plant.psi"].to_numpy(), steered)
    before = replay.time <= applied + 1e-9
    assert np.array_equal(plain["plant.psi"][before], steered[before])
    assert not np.array_equal(plain["plant.psi"][~before], steered[~before])  # the change changed the run
    # the refusals: one clear line each, to the client and on the terminal; the run unharmed
    statuses = [m["status"] for m in live["client"] if "status" in m]
    assert any("cannot set 'controller.no_such_gain'" in s for s in statuses), statuses
    assert any("cannot set controller.phi to 'wide': valid is a finite number" in s for s in statuses), statuses
    assert "cannot set 'controller.no_such_gain'" in live["stderr"] and "'wide'" in live["stderr"]
    assert len(json.loads(json.dumps(steering["t"]))) == 1
    assert "Traceback" not in live["stderr"] and "1001 messages" not in live["stdout"]


@pytest.mark.parametrize("address, said", [("70000", "valid is [HOST:]PORT"), ("-1", "valid is [HOST:]PORT"),
                                           ("http", "valid is [HOST:]PORT"),
                                           ("203.0.113.7:8765", "cannot listen there")])
def test_a_live_address_that_cannot_serve_is_one_line_before_the_run(tmp_path, address, said):
    run = _cli("run", SCENARIO1, "--stop-time", "1", "--live", address, "-o", tmp_path / "s.mcap")
    assert run.returncode == 2 and "Traceback" not in run.stderr, run.stderr
    assert said in run.stderr and "live" in run.stderr, run.stderr
    assert not (tmp_path / "s.mcap").exists()


def test_a_live_port_in_use_is_refused_by_name(tmp_path):
    import socket
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        run = _cli("run", SCENARIO1, "--stop-time", "1", "--live", port, "-o", tmp_path / "s.mcap")
    assert run.returncode == 2 and f"127.0.0.1:{port}: cannot listen there (the port is in use)" in run.stderr, \
        run.stderr


def test_a_live_run_to_csv_streams_and_writes_its_table(tmp_path):
    run = _cli("run", SCENARIO1, "--stop-time", "2", "--live", "0", "-o", tmp_path / "s.csv", "-q")
    assert run.returncode == 0 and "live: ws://127.0.0.1:" in run.stderr, run.stderr
    assert (tmp_path / "s.csv").read_text().count("\n") == 1 + 201  # the header and steps 0..200


def _decoded(path, topic):
    """(log time s, message) of ``topic``, decoded by Google's protobuf runtime from the schema the
    log stores (a FileDescriptorSet), not by this project's code."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    from mcap.reader import make_reader
    out, cls = [], None
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=[topic]):
            if cls is None:
                assert channel.message_encoding == "protobuf" and schema.encoding == "protobuf"
                pool = descriptor_pool.DescriptorPool()
                for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                    pool.Add(file)
                cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            out.append((message.log_time / 1e9, cls.FromString(message.data)))
    return out


def test_the_vehicle_s_pose_in_the_log_is_foxglove_s_schema_and_the_integrated_track(tmp_path):
    """The position against a trapezoidal integration of the logged U and psi done here with numpy,
    the yaw against pi/2 - psi (east-north-up), the arrow against the desired heading."""
    import math
    from orchestrator.records.logs import read_channels
    log = tmp_path / "s3.mcap"
    run = _cli("run", ROOT / "ssp" / "scenario3.json", "--live", "0", "-o", log, "-q")
    assert run.returncode == 0, run.stderr
    plant = read_channels(log, ["/plant", "/reference"])
    t, psi, U = (np.array(plant["/plant"][k]) for k in ("t", "psi", "U"))
    psi_d = np.array(plant["/reference"]["psi_d"])
    north = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(t) * (U[1:] * np.cos(psi[1:]) + U[:-1] * np.cos(psi[:-1])))])
    east = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(t) * (U[1:] * np.sin(psi[1:]) + U[:-1] * np.sin(psi[:-1])))])
    poses = _decoded(log, "/vehicle/tf")
    assert len(poses) == 801 and poses[-1][0] == pytest.approx(80.0)
    for when, tf in poses:
        k = int(round(when / 0.01))
        assert tf.parent_frame_id == "world" and tf.child_frame_id == "auv"
        assert tf.translation.x == pytest.approx(east[k], abs=1e-9) and tf.translation.y == pytest.approx(north[k], abs=1e-9)
        yaw = 2.0 * math.atan2(tf.rotation.z, tf.rotation.w)
        assert math.remainder(yaw - (math.pi / 2 - psi[k]), 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        assert tf.timestamp.seconds * 10**9 + tf.timestamp.nanos == int(round(when * 1e9))  # google.protobuf.Timestamp
    assert abs(north[-1]) + abs(east[-1]) > 10.0  # it went somewhere: 80 s at 0.4-0.8 m/s
    scenes = _decoded(log, "/vehicle/scene")
    assert len(scenes) == 161
    for when, scene in scenes[::10]:  # the arrow in the auv frame: with the frame's yaw, the desired heading's
        k = int(round(when / 0.01))
        entity = scene.entities[0]
        assert entity.frame_id == "auv" and entity.frame_locked
        arrow = entity.arrows[0].pose.orientation
        yaw = 2.0 * math.atan2(arrow.z, arrow.w) + (math.pi / 2 - psi[k])
        assert math.remainder(yaw - (math.pi / 2 - psi_d[k]), 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    path = _decoded(log, "/vehicle/path")
    assert len(path) == 41 and len(path[-1][1].poses) == 81  # every 2 s, a pose a second
    for (e, n), pose in zip(((east[k], north[k]) for k in range(0, 8001, 100)), path[-1][1].poses):
        assert pose.position.x == pytest.approx(e, abs=1e-9) and pose.position.y == pytest.approx(n, abs=1e-9)


def test_the_shipped_foxglove_layout_is_current_and_names_only_what_a_live_run_logs(tmp_path):
    import json
    import re
    import subprocess
    import sys
    from mcap.reader import make_reader
    check = subprocess.run([sys.executable, str(ROOT / "scripts" / "make_foxglove_layout.py"), "--check"],
                           capture_output=True, text=True, timeout=120)
    assert check.returncode == 0, check.stdout + check.stderr
    text = (ROOT / "docs" / "foxglove-layout.json").read_text()
    paths = set(re.findall(r'"value": "(/[a-z_/]+)\.([A-Za-z_]+)"', text))
    topics = set(re.findall(r'"(/vehicle/[a-z]+)"', text))
    log = tmp_path / "s3.mcap"
    assert _cli("run", ROOT / "ssp" / "scenario3.json", "--stop-time", "1", "--live", "0", "-o", log, "-q").returncode == 0
    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
    fields = {}
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        fields[channel.topic] = set(json.loads(schema.data).get("properties", {})) if schema.encoding == "jsonschema" \
            else {"(protobuf)"}
    assert len(paths) >= 8 and topics == {"/vehicle/scene", "/vehicle/path"}
    for topic, field in paths:
        assert field in fields.get(topic, set()), (topic, field)
    assert topics <= set(fields)
    panels = set(re.findall(r'"panelType": "([A-Za-z]+)"', text))
    assert panels == {"Plot", "ThreeDee", "Parameters"}


def test_pause_resume_and_a_new_factor_from_another_thread_as_the_live_app_sends_them():
    """Paced at 2x, 6 s of simulated time: paused 0.6 s after 0.5 s of wall time, then at 4x from
    1.5 s: 0.5 s (1 s simulated) + 0.6 s paused + 0.4 s (0.8 s) + 4.2 s / 4 = 2.55 s."""
    import threading
    from orchestrator import Pacer
    pacer = Pacer(2.0)
    start = {}

    def app():
        time.sleep(0.5)
        pacer.pause()
        time.sleep(0.6)
        pacer.resume()
        time.sleep(0.4)
        pacer.set_factor(4.0)

    class Start(Observer):
        def stepped(self, k, t):
            if k == 0:
                start["wall"] = time.monotonic()
                threading.Thread(target=app, daemon=True).start()

    result = orchestrator.simulate(SCENARIO1, stop_time=6.0, record=None, observers=[Start(), pacer])
    wall = time.monotonic() - start["wall"]
    assert result.completed and abs(wall - 2.55) < 0.08, wall
    assert pacer.paused_s == pytest.approx(0.6, abs=0.05)

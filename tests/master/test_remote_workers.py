"""Campaigns on a Dask cluster that shares no file system with the client: a scheduler and two
workers started by hand, the workers from a wheel install (tests/conftest.py ``wheel_venv``) in a
mount namespace where the checkout and the client's folder are empty tmpfs mounts. The rows must
equal a LocalCluster run's, the kept logs must land in the client's folder, and workers of other
versions must be refused before any case runs."""
from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fmu_harness import ROOT
from orchestrator import campaigns

METRICS = ["settle_s", "overshoot_pct", "rudder_sat", "bow_tv", "psi_final_deg"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _can_hide_folders() -> bool:
    if sys.platform != "linux" or os.geteuid() != 0 or shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs none /mnt 2>/dev/null || "
                            "mount -t tmpfs none /tmp/.unshare-probe"], capture_output=True)
    return probe.returncode == 0


class Cluster:
    """A scheduler on a free port and workers started by hand; all stopped at the end."""

    def __init__(self, tmp: Path):
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.processes = []
        self.tmp = tmp
        self.processes.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(self.port),
             "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=open(tmp / "scheduler.log", "w")))

    def worker(self, command: list[str], env: dict, name: str) -> None:
        self.processes.append(subprocess.Popen(command, env=env, cwd="/", stdout=subprocess.DEVNULL,
                                               stderr=open(self.tmp / f"{name}.log", "w")))

    def wait_for(self, workers: int, timeout: float = 120):
        from distributed import Client
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                with Client(self.address, timeout="5s") as client:
                    if len(client.scheduler_info()["workers"]) >= workers:
                        return
            except OSError:
                pass
            time.sleep(1)
        logs = "\n".join(p.read_text()[-1500:] for p in self.tmp.glob("*.log"))
        raise AssertionError(f"{workers} workers did not join {self.address}:\n{logs}")

    def stop(self):
        for p in reversed(self.processes):
            p.terminate()
        for p in self.processes:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


def _worker_command(python: Path, address: str, local: Path) -> list[str]:
    return [str(python), "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--nworkers", "1",
            "--no-dashboard", "--local-directory", str(local)]


def _campaign(folder: Path) -> Path:
    """The shipped speed-and-turn grid, its logs kept, in the client's own folder."""
    doc = json.loads((ROOT / "ssp" / "campaigns" / "speed-step.json").read_text())
    doc["system"] = str(ROOT / "ssp" / "scenario1.json")
    doc["keep_logs"] = "all"
    path = folder / "speed-step.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.skipif(not _can_hide_folders(), reason="needs root and unshare -m on Linux to hide the checkout")
def test_workers_that_cannot_see_the_clients_files_give_the_rows_of_a_local_cluster(wheel_venv, tmp_path):
    client_dir = tmp_path / "client"
    client_dir.mkdir()
    c = campaigns.load(_campaign(client_dir))
    local = campaigns.run(c, client_dir / "local", workers=2, progress=False, announce=lambda t: None)
    assert local["ok"] == len(c.cases) == 12

    cluster = Cluster(tmp_path)
    try:
        hidden = [ROOT, client_dir]  # the checkout (its FMUs, its venv) and everything the client wrote
        mounts = " && ".join(f"mount -t tmpfs none {p}" for p in hidden)
        for k in range(2):
            scratch = tmp_path / f"worker{k}"
            scratch.mkdir()
            command = _worker_command(wheel_venv["python"], cluster.address, scratch)
            cluster.worker(["unshare", "-m", "sh", "-c", f"{mounts} && exec " + " ".join(command)],
                           {**wheel_venv["env"], "HOME": str(scratch)}, f"worker{k}")
        cluster.wait_for(2)
        from distributed import Client
        with Client(cluster.address) as client:
            seen = client.run(lambda: [os.listdir(p) for p in hidden])
            where = client.run(lambda: __import__("orchestrator").__file__)
        assert all(v == [[], []] for v in seen.values()), seen  # they see nothing of the client's
        assert all(str(wheel_venv["site"]) in v for v in where.values()), where

        remote = campaigns.run(c, client_dir / "remote", scheduler=cluster.address, progress=False,
                               announce=lambda t: None)
        assert remote["ok"] == 12, remote
        a = campaigns.read_rows(client_dir / "local").set_index("case").sort_index()
        b = campaigns.read_rows(client_dir / "remote").set_index("case").sort_index()
        for m in METRICS:
            assert np.isfinite(a[m].to_numpy()).any(), m  # a metric, not a column of NaN on both sides
            assert np.array_equal(a[m].to_numpy(), b[m].to_numpy(), equal_nan=True), m
        assert set(b["worker"]) != set(a["worker"])  # the remote rows were made by the remote workers
        for log in b["log"]:
            assert Path(log).is_file() and Path(log).parent == (client_dir / "remote" / "logs").resolve()
        # resume: nothing left to run, the rows unchanged
        again = campaigns.run(c, client_dir / "remote", scheduler=cluster.address, resume=True,
                              progress=False, announce=lambda t: None)
        assert again["ran"] == 0
    finally:
        cluster.stop()


def test_workers_of_other_versions_are_refused_before_any_case_runs(tmp_path):
    """A worker whose numpy reports another version (a dist-info of numpy 1.0.0 first on its
    path): one line naming the worker and both versions, and no row."""
    fake = tmp_path / "fake"
    info = fake / "numpy-1.0.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: numpy\nVersion: 1.0.0\n")
    cluster = Cluster(tmp_path)
    try:
        env = {**os.environ, "PYTHONPATH": f"{fake}:{os.environ.get('PYTHONPATH', '')}"}
        cluster.worker(_worker_command(Path(sys.executable), cluster.address, tmp_path), env, "worker")
        cluster.wait_for(1)
        c = campaigns.load(_campaign(tmp_path))
        with pytest.raises(campaigns.CampaignError) as err:
            campaigns.run(c, tmp_path / "out", scheduler=cluster.address, progress=False, announce=lambda t: None)
        import numpy
        message = str(err.value)
        assert "\n" not in message and "numpy 1.0.0" in message and f"the client: {numpy.__version__}" in message
        assert "tcp://127.0.0.1" in message
        assert not (tmp_path / "out" / "results.parquet").exists()
    finally:
        cluster.stop()

"""Caches that cannot lie or fail loudly: the C stepper's compiled library in the user's cache is
checked against the record of its compilation, a campaign worker's content-addressed FMU store
against the sha256 its name promises, and folders that cannot be written give one line, not a
traceback."""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fmu_harness import ROOT
from orchestrator.campaigns import shipping
from orchestrator.master import stepper_build

STEPPER_CHECK = ("import sys; from orchestrator.master import stepper; lib = stepper.library(); "
                 "print('C' if lib is not None else 'Python', lib._name if lib is not None else '')")


def _stepper(env) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", STEPPER_CHECK], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.skipif(sys.platform != "linux", reason="the C stepper is built on Linux here")
def test_a_damaged_stepper_in_the_cache_is_compiled_again_with_one_line(tmp_path):
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache")}
    first = _stepper(env)
    assert first.stdout.startswith("C "), first.stderr
    library = Path(first.stdout.split()[1])
    if "/prebuilt/" in str(library):
        pytest.skip("this install carries a prebuilt stepper: the cache is not used")
    assert stepper_build.verified(library) is True
    # truncated (it would die with SIGBUS when loaded), then replaced by another library
    library.write_bytes(library.read_bytes()[:4096])
    again = _stepper(env)
    assert again.stdout.startswith("C "), again.stderr
    assert again.stderr.count("is not the library compiled there (damaged or replaced): compiled again") == 1
    assert stepper_build.verified(library) is True
    other = tmp_path / "other.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-x", "c", "-", "-o", str(other)], input="int nothing(void){return 0;}",
                   text=True, check=True)
    library.write_bytes(other.read_bytes())
    third = _stepper(env)
    assert third.stdout.startswith("C ") and "compiled again" in third.stderr, third.stderr


@pytest.mark.skipif(sys.platform != "linux", reason="the C stepper is built on Linux here")
def test_a_cache_that_cannot_be_written_gives_way_to_the_temporary_folder(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    env = {**os.environ, "XDG_CACHE_HOME": str(blocker), "TMPDIR": str(tmp_path / "tmp")}
    (tmp_path / "tmp").mkdir()
    run = _stepper(env)
    assert run.returncode == 0 and "Traceback" not in run.stderr, run.stderr
    assert run.stdout.startswith("C "), run.stdout + run.stderr


class _Worker:
    def __init__(self, folder):
        self.local_directory = str(folder)


def _store(tmp_path):
    data = b"PK\x03\x04 an FMU's bytes"
    sha = hashlib.sha256(data).hexdigest()
    return sha, shipping.FmuStore({sha: ("Plant.fmu", data)}), data


def test_a_worker_s_fmu_store_checks_what_it_finds_against_its_name(tmp_path, capsys):
    sha, store, data = _store(tmp_path)
    target = tmp_path / shipping.FMU_FOLDER / sha / "Plant.fmu"
    target.parent.mkdir(parents=True)
    target.write_bytes(b"PK\x03\x04 another FMU put there")
    store.setup(_Worker(tmp_path))
    assert shipping.local_fmus[sha] == target and target.read_bytes() == data
    assert "is not the FMU its name promises (its sha256 differs): written again" in capsys.readouterr().err
    store.setup(_Worker(tmp_path))  # now right: kept as it is, without a word
    assert capsys.readouterr().err == ""


def test_a_worker_that_cannot_store_an_fmu_uses_the_temporary_folder_or_says_why(tmp_path, monkeypatch):
    sha, store, data = _store(tmp_path)
    blocked = tmp_path / "local-is-a-file"
    blocked.write_text("")
    monkeypatch.setattr(shipping.tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    store.setup(_Worker(blocked))
    assert shipping.local_fmus[sha].read_bytes() == data and str(tmp_path / "tmp") in str(shipping.local_fmus[sha])
    also_blocked = tmp_path / "tmp-is-a-file"
    also_blocked.write_text("")
    monkeypatch.setattr(shipping.tempfile, "gettempdir", lambda: str(also_blocked))
    store.setup(_Worker(blocked))
    assert sha not in shipping.local_fmus and "Not a directory" in shipping.unstored[sha]
    from orchestrator.campaigns.worker import _system
    from orchestrator.systems.model import Component, System
    system = System(path=tmp_path / "s.json", name="s", components=[Component(name="plant", fmu=tmp_path / "Plant.fmu",
                                                                              fmu_text="Plant.fmu", parameters={})],
                    connections=[], start=0.0, stop=1.0, step=0.01)
    with pytest.raises(RuntimeError, match="this worker cannot store its copy of Plant.fmu .*Not a directory"):
        _system({"system_key": "k", "experiment": (0.0, 1.0, 0.01, "gauss-seidel"), "system": system,
                 "fmus": {"plant": sha}})
    shipping.unstored.pop(sha, None)


UNPACK_AND_WAIT = ("import sys, time; from pathlib import Path; from orchestrator.master.slave import unpacked; "
                   "print(Path(unpacked(Path(sys.argv[1]))).parent, flush=True); time.sleep(float(sys.argv[2]))")


def _unpacker(tmp_path, seconds):
    from fmu_harness import fmu_path
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    proc = subprocess.Popen([sys.executable, "-c", UNPACK_AND_WAIT, str(fmu_path("PID")), str(seconds)], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, text=True)
    return proc, Path(proc.stdout.readline().strip())


def test_the_unpacked_fmus_of_a_killed_process_are_removed_by_the_next_and_a_live_one_s_kept(tmp_path):
    live, live_folder = _unpacker(tmp_path, 60)
    killed, killed_folder = _unpacker(tmp_path, 60)
    killed.kill()
    killed.wait()
    assert killed_folder.is_dir()  # a kill -9 runs no exit handler
    after, after_folder = _unpacker(tmp_path, 0)
    after.wait()
    assert not killed_folder.exists()  # removed by the next process that unpacked
    assert live_folder.is_dir()  # its owner still runs
    assert not after_folder.exists()  # a normal exit removes its own
    live.kill()
    live.wait()


POOL = ("import multiprocessing, sys; from pathlib import Path\n"
        "import orchestrator  # as reproduce does: the master in the main process, the runs in its pool\n"
        "def work(path):\n"
        "    from orchestrator.master.slave import unpacked\n"
        "    return str(Path(unpacked(Path(path))).parent)\n"
        "if __name__ == '__main__':\n"
        "    with multiprocessing.get_context('fork').Pool(2) as pool:\n"
        "        print('\\n'.join(set(pool.map(work, [sys.argv[1]] * 4))))\n")


def test_pool_workers_leave_no_unpacked_fmus(tmp_path):
    """multiprocessing's workers end through os._exit, past atexit (reproduce's pool left two
    folders a run)."""
    from fmu_harness import fmu_path
    script = tmp_path / "pool.py"
    script.write_text(POOL)
    run = subprocess.run([sys.executable, str(script), str(fmu_path("PID"))], cwd=ROOT, capture_output=True, text=True,
                         env={**os.environ, "TMPDIR": str(tmp_path)}, timeout=300)
    assert run.returncode == 0, run.stderr
    folders = [Path(line) for line in run.stdout.split()]
    assert folders and not any(f.exists() for f in folders), folders
    assert list(tmp_path.glob("orchestrator_fmus_*")) == []

"""The runs stay what they were: every output and local of scenarios 1, 2 and 3 and of the
recommended controller, against trajectories stored before the work on the cost of a step
(tests/fixtures/trajectories.npz, every 20th step, made at commit 911bded by ``store()``; the
recommended controller's stored again when its path's clock, jerk margins and braking reserve
changed, issue 30).
Speed work must not change a result by more than round-off: 1e-12 in each signal's unit.

Regenerate only when a result is meant to change, and say so in the commit:
``python tests/study/test_trajectories.py --store``.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "tests" / "fixtures" / "trajectories.npz"
RUNS = ("scenario1", "scenario2", "scenario3", "scenario3_best")
EVERY = 20
TOLERANCE = 1e-12


def _run(name: str):
    import orchestrator
    result = orchestrator.simulate(ROOT / "ssp" / f"{name}.json")
    assert result.completed, result.reason
    return result


def store() -> None:
    data = {}
    for name in RUNS:
        r = _run(name)
        data[f"{name}/time"] = r.time[::EVERY]
        for n in r.signals:
            if r.causality[n] in ("output", "local"):
                data[f"{name}/{n}"] = r[n][::EVERY]
    np.savez_compressed(FIXTURE, **data)


@pytest.fixture(scope="module")
def stored():
    with np.load(FIXTURE) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("name", RUNS)
def test_every_signal_is_the_stored_one_to_round_off(name, stored):
    r = _run(name)
    names = [k.split("/", 1)[1] for k in stored if k.startswith(f"{name}/") and not k.endswith("/time")]
    assert len(names) > 20
    assert np.array_equal(r.time[::EVERY], stored[f"{name}/time"])
    worst = {}
    for n in names:
        d = np.max(np.abs(r[n][::EVERY] - stored[f"{name}/{n}"]))
        if not d <= TOLERANCE:
            worst[n] = float(d)
    assert not worst, f"{name}: signals that moved by more than {TOLERANCE:g}: {worst}"


if __name__ == "__main__" and "--store" in sys.argv:
    sys.path.insert(0, str(ROOT))
    store()
    print(f"wrote {FIXTURE}")

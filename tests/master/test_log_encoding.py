"""The log writer's JSON (orchestrator/records/logwriter.py, ChannelEncoder) against Python's own
json module: every value back exactly, Booleans as true/false, non-finite values as null (JSON
has none), a selection keeps only what was asked, names that need escaping stay valid JSON."""
from __future__ import annotations

import json
import math
import random

from orchestrator.records.logwriter import ChannelEncoder

VARIABLES = [["psi", "Real", "rad", "", "output"], ["r", "Real", "rad/s", "", "output"],
             ['odd "name" 100%', "Real", None, "", "local"], ["iterations", "Integer", None, "", "output"],
             ["hold", "Boolean", None, "", "local"]]


def test_every_value_comes_back_exactly_with_its_json_type():
    enc = ChannelEncoder("/x", VARIABLES, None)
    rng = random.Random(7)
    for _ in range(2000):
        reals = [rng.uniform(-1e3, 1e3) * 10 ** rng.randint(-320, 300) for _ in range(3)]
        values = (*reals, rng.randint(-2**31, 2**31 - 1), rng.randint(0, 1))
        back = json.loads(enc.encode(values))
        assert list(back) == [v[0] for v in VARIABLES]
        assert [back[v[0]] for v in VARIABLES[:3]] == reals  # the same doubles, bit for bit
        assert back["iterations"] == values[3] and type(back["iterations"]) is int
        assert back["hold"] is bool(values[4])


def test_non_finite_values_are_null_and_the_rest_stays():
    enc = ChannelEncoder("/x", VARIABLES, None)
    back = json.loads(enc.encode((math.nan, math.inf, -math.inf, 3, 0)))
    assert back == {"psi": None, "r": None, 'odd "name" 100%': None, "iterations": 3, "hold": False}


def test_a_selection_keeps_only_its_variables_in_the_declared_order():
    enc = ChannelEncoder("/x", VARIABLES, ["hold", "psi"])
    back = json.loads(enc.encode((0.25, 1.0, 2.0, 7, 1)))
    assert back == {"psi": 0.25, "hold": True}

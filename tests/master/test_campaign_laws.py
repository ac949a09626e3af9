"""Campaigns that compare laws: a factor that changes which FMU fills a component (its rows
against systems written by hand), and crossed designs (every sample point at every value of a
factor: paired draws) against the design of the other factors alone and known Sobol' indices."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from fmu_harness import ROOT
from orchestrator import campaigns
from orchestrator.campaigns import design
from orchestrator.cli import main
from test_campaigns import SYSTEM, write_campaign


# --- a factor that changes which FMU fills a component -------------------------------------------
FMUS = ROOT / "fmus"
LAWS = {"SMC": {"controller": {"fmu": str(FMUS / "SMC.fmu"), "parameters": {"lambda": 1.5}}},
        "PID": {"controller": {"fmu": str(FMUS / "PID.fmu"), "parameters": {"Kp": 30.0}}}}


def _law_campaign(folder: Path, **changes) -> Path:
    doc = {"factors": {"law": {"components": LAWS, "label": "controller"}, "U": {"values": [0.3, 0.6]}},
           "set": {"plant.U0": "U", "reference.speed_table": "0 {U}"}, "design": {"type": "grid"}}
    doc.update(changes)
    return write_campaign(folder, **doc)


def test_a_campaign_compares_laws_and_each_row_is_the_run_of_that_law_s_own_system(tmp_path):
    """Each row equals a single run of a system file written by hand with that FMU in the loop (the
    independent expectation), and the law's level is the row's column."""
    c = campaigns.load(_law_campaign(tmp_path))
    assert sorted({case.variant for case in c.cases}) == ["law=PID", "law=SMC"] and len(c.cases) == 4
    campaigns.run(c, tmp_path / "out", workers=2, progress=False, announce=lambda t: None)
    rows = campaigns.read_rows(tmp_path / "out").set_index(["law", "U"])
    base = json.loads(SYSTEM.read_text())
    for law, fills in LAWS.items():
        for U in (0.3, 0.6):
            doc = json.loads(json.dumps(base))
            for comp in doc["components"]:
                comp["fmu"] = str((SYSTEM.parent / comp["fmu"]).resolve())
                if comp["name"] == "controller":
                    comp["fmu"], comp["parameters"] = fills["controller"]["fmu"], fills["controller"]["parameters"]
            by_hand = tmp_path / f"{law}-{U}.json"
            by_hand.write_text(json.dumps(doc))
            from orchestrator import simulate
            result = simulate(by_hand, stop_time=4.0, output=None, parameters={
                "plant.U0": U, "reference.speed_table": f"0 {U}"})
            assert rows.loc[(law, U), "psi_final_deg"] == pytest.approx(math.degrees(result["plant.psi"][-1]),
                                                                         rel=1e-9), (law, U)
    # the two laws differ (a factor that filled nothing would give equal rows)
    assert rows.loc[("SMC", 0.6), "psi_final_deg"] != rows.loc[("PID", 0.6), "psi_final_deg"]


LAW_INVALID = [
    ({"law": {"components": {"X": {"autopilot": {"fmu": str(FMUS / "SMC.fmu")}}}}}, "$.factors (law=X)",
     "component 'autopilot'"),
    ({"law": {"components": {"X": {"controller": {"fmu": str(FMUS / "Nowhere.fmu")}}}}}, "$.factors (law=X)",
     "Nowhere.fmu"),
    ({"law": {"components": {"X": {"controller": {"fmu": str(FMUS / "SMC.fmu"), "parameters": {"Kp": 1.0}}}}}},
     "$.factors (law=X)", "Kp"),
    ({"law": {"components": {"X": {"controller": {"fmu": str(FMUS / "SMC.fmu")}}}, "values": [1]}},
     "$.factors.law", "not values and components"),
]


@pytest.mark.parametrize("factors, where, why", LAW_INVALID, ids=[w[2] for w in LAW_INVALID])
def test_a_bad_level_of_a_components_factor_is_named(tmp_path, capsys, factors, where, why):
    path = write_campaign(tmp_path, factors={**factors, "U": {"values": [0.3]}},
                          set={"plant.U0": "U"}, design={"type": "grid"})
    assert main(["campaign", "validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: {where}" in err and why in err, err
    assert "Traceback" not in err


def test_a_set_target_must_be_a_variable_of_every_law_s_system(tmp_path, capsys):
    """controller.lambda is the SMC's; the PID has none: the target is refused, naming it."""
    path = _law_campaign(tmp_path, set={"controller.lambda": 2.0, "plant.U0": "U"})
    assert main(["campaign", "validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "$.set.controller.lambda" in err and "not a variable" in err, err


# --- crossed designs: every sample point at every value of a discrete factor ----------------------
def test_a_crossed_design_runs_every_point_at_every_value_and_each_value_is_the_design_alone():
    """lhs over (a, b) crossed with law: each law's rows are, in index order, exactly the lhs design
    of (a, b) alone with the same seed (the independent expectation: design.cases without cross)."""
    import pandas as pd
    spec = {"a": {"low": 0.0, "high": 1.0}, "law": {"values": ["x", "y", "z"]}, "b": {"low": 2.0, "high": 3.0}}
    crossed = design.cases(design.factors(spec), {"type": "lhs", "samples": 7, "seed": 4, "cross": ["law"]})
    alone = design.cases(design.factors({k: v for k, v in spec.items() if k != "law"}),
                         {"type": "lhs", "samples": 7, "seed": 4})
    rows = pd.DataFrame(crossed)
    assert len(rows) == 21 and list(rows.columns) == ["a", "law", "b"]
    for law in ("x", "y", "z"):
        part = rows[rows["law"] == law][["a", "b"]].to_dict("records")
        assert part == alone, law
    assert design.count(design.factors(spec), {"type": "lhs", "samples": 7, "seed": 4, "cross": ["law"]}) == 21


def test_sobol_indices_of_each_crossed_value_are_those_of_its_own_function():
    """Y = x1 + 2 x2 under law p, 2 x1 + x2 under law q, on a saltelli design crossed with law:
    S_T = 0.2, 0.8 for p and 0.8, 0.2 for q (additive: S1 = ST)."""
    import pandas as pd
    from orchestrator.campaigns.sensitivity import sobol_indices
    spec = {"type": "saltelli", "samples": 512, "seed": 3, "cross": ["law"]}
    factors = design.factors({"x1": {"low": 0.0, "high": 1.0}, "x2": {"low": 0.0, "high": 1.0},
                              "law": {"values": ["p", "q"]}})
    rows = pd.DataFrame(design.cases(factors, spec))
    rows["index"] = range(len(rows))
    rows["y"] = np.where(rows["law"] == "p", rows["x1"] + 2 * rows["x2"], 2 * rows["x1"] + rows["x2"])
    for law, (e1, e2) in (("p", (0.2, 0.8)), ("q", (0.8, 0.2))):
        s = sobol_indices(spec, ["x1", "x2"], rows[rows["law"] == law], "y")["indices"]
        assert s["x1"]["ST"] == pytest.approx(e1, abs=0.04) and s["x2"]["ST"] == pytest.approx(e2, abs=0.04), law
    with pytest.raises(ValueError, match="needs all"):  # a level with a case missing is not a design
        sobol_indices(spec, ["x1", "x2"], rows[rows["law"] == "p"].iloc[1:], "y")


@pytest.mark.parametrize("design_spec, why", [
    ({"type": "lhs", "samples": 4, "seed": 1, "cross": ["speed"]}, "'speed' is not a factor"),
    ({"type": "lhs", "samples": 4, "seed": 1, "cross": ["turn_deg"]}, "'turn_deg' is not discrete"),
    ({"type": "grid", "cross": ["U"]}, "a grid crosses every factor already"),
])
def test_a_bad_cross_is_refused_naming_it(tmp_path, capsys, design_spec, why):
    path = write_campaign(tmp_path, design=design_spec)
    assert main(["campaign", "validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: $.design.cross" in err and why in err, err


def test_a_level_that_keeps_a_component_s_fmu_adds_its_parameters_to_the_file_s():
    """The recommended controller as a level of the laws campaign is the hand-written
    ssp/scenario3_best.json: the reference keeps the scenario's profile and takes the governor."""
    from orchestrator import load
    c = campaigns.load(ROOT / "ssp" / "campaigns" / "uncertainty-laws.json", check_cases=False)
    made, by_hand = c.systems["law=Recommended"], load(ROOT / "ssp" / "scenario3_best.json")
    for name in ("reference", "controller", "allocator", "plant"):
        assert made.component(name).parameters == by_hand.component(name).parameters, name
        assert made.component(name).fmu.resolve() == by_hand.component(name).fmu.resolve(), name
    other = c.systems["law=IntegralSMC-CA"].component("controller")
    assert other.fmu.name == "IntegralSMC.fmu" and other.parameters == {}  # another FMU: the file's are not its

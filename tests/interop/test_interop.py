"""Third-party tools run what this project makes: libcosim, fmu-manipulation-toolbox, fmpy.

Each libcosim run is in its own process (orchestrator.export.interop)."""
from __future__ import annotations

import json
import math

import subprocess
import sys
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.ssp.ssd import read_ssd
from fmpy.validation import validate_fmu
from mcap.reader import make_reader

import build_fmus
from fmu_harness import FMU_DIR, ROOT
from orchestrator.cli import main
from orchestrator.export.interop import in_subprocess
from orchestrator.records.logs import read_channels

pytest.importorskip("libcosimpy")
SCENARIO3 = ROOT / "ssp" / "scenario3.json"
# libcosim and the orchestrator's Jacobi master do the same arithmetic in the same order; they
# differ only in how the time of a step is formed (integer nanoseconds against start + k h),
# which enters through the disturbance sin(2 pi t / T_d) at the 1e-16 level. Over 8000 steps
# that stays far below 1e-9 rad.
SAME_MASTER_TOLERANCE = 1e-9


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("interop")
    ssp = d / "scenario3.ssp"
    assert main(["export-ssp", str(SCENARIO3), "-o", str(ssp)]) == 0
    runs = {}
    for algorithm in ("jacobi", "gauss-seidel"):
        runs[algorithm] = d / f"{algorithm}.mcap"
        assert main(["run", str(SCENARIO3), "-o", str(runs[algorithm]), "--algorithm", algorithm, "-q"]) == 0
    return d, ssp, runs


SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"


def plant(path):
    return {k: np.asarray(v) for k, v in read_channels(path, ["/plant"])["/plant"].items()}


def test_exported_ssp_is_valid_against_the_ssp_1_0_schema(exported):
    _, ssp, _ = exported
    ssd = read_ssd(str(ssp), validate=True)
    assert {e.name for e in ssd.system.elements} == {"reference", "controller", "allocator", "plant"}
    # every connection of the system file, read back by fmpy's SSP reader (an independent parser)
    assert len(ssd.system.connections) == len(json.loads(SCENARIO3.read_text())["connections"]) == 12
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        text = z.read("SystemStructure.ssd").decode()
    assert {"resources/Plant.fmu", "resources/SMC.fmu", "resources/Allocator.fmu", "resources/Reference.fmu"} <= names
    assert 'baseStepSize="0.01"' in text and "osp:FixedStepAlgorithm" in text
    # parameters travel inline, and as numbers: some tools pass no String to an FMU (OMSimulator)
    assert "ssv:String" not in text and "ssc:String" not in text
    root = ET.fromstring(text)
    bound = {p.get("name"): next(iter(p)).get("value") for p in root.iter(f"{{{SSV}}}Parameter")}
    assert bound["heading_points"] == "2" and float(bound["heading_time_2"]) == 30.0
    assert float(bound["heading_value_2"]) == math.radians(-60.0)  # the table's -60 deg, the same double
    # the step where OMSimulator reads it: the system's first annotation
    first = root.find(f"{{{SSD}}}System/{{{SSD}}}Annotations")[0]
    assert first.get("type") == "org.openmodelica" and 'stepSize="0.01"' in ET.tostring(first).decode()


def test_libcosim_runs_the_exported_ssp_like_the_jacobi_master(exported):
    d, ssp, runs = exported
    series, report = in_subprocess(["system", str(ssp), "--stop", "80", "--step", "0.01", "--var", "plant.psi"],
                                   d / "libcosim.npz")
    lc = series["plant.psi"]
    jac, gs = plant(runs["jacobi"]), plant(runs["gauss-seidel"])
    n = len(lc)
    assert n == 8000 and report["samples"] == 8000
    assert np.max(np.abs(lc - jac["psi"][:n])) < SAME_MASTER_TOLERANCE
    # Gauss-Seidel differs by its shorter delays (three fewer steps in the loop): bounded by
    # 3 h max|r|, and not zero.
    diff = np.max(np.abs(lc - gs["psi"][:n]))
    assert 0 < diff <= 3 * 0.01 * np.max(np.abs(gs["r"]))


@pytest.mark.parametrize("name", build_fmus.FMU_NAMES)
def test_every_component_fmu_runs_alone_in_libcosim(tmp_path, name):
    series, report = in_subprocess(["fmu", str(FMU_DIR / f"{name}.fmu"), "--stop", "1", "--step", "0.01"],
                                   tmp_path / "out.npz")
    outputs = [v.name for v in read_model_description(str(FMU_DIR / f"{name}.fmu")).modelVariables
               if v.causality == "output" and v.type == "Real"]
    assert set(outputs) <= set(series)
    for key in outputs:
        assert len(series[key]) == 100 and np.all(np.isfinite(series[key]))
    if name == "Reference":
        assert series["psi_d"][-1] == pytest.approx(np.radians(30))  # its default table: 30 deg


def test_round_trip_through_ssp_gives_the_same_log_payloads(exported, tmp_path):
    _, ssp, _ = exported
    a, b = tmp_path / "json.mcap", tmp_path / "ssp.mcap"
    assert main(["run", str(SCENARIO3), "-o", str(a), "-q"]) == 0
    assert main(["validate", str(ssp)]) == 0
    assert main(["run", str(ssp), "-o", str(b), "-q"]) == 0

    def payloads(path):
        with open(path, "rb") as f:
            return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages(log_time_order=True)]
    pa, pb = payloads(a), payloads(b)
    assert len(pa) == len(pb) == 4 * 8001
    assert pa == pb


@pytest.fixture(scope="module")
def container(exported):
    d, _, _ = exported
    out = d / "loop.fmu"
    assert main(["export-container", str(SCENARIO3), "-o", str(out)]) == 0
    return out


def test_container_fmu_passes_both_checkers(container):
    assert validate_fmu(str(container)) == []
    exe = ROOT / ".venv" / "bin" / "fmutool"
    exe = str(exe) if exe.exists() else str(__import__("pathlib").Path(sys.executable).with_name("fmutool"))
    r = subprocess.run([exe, "-input", str(container), "-check"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "No semantic error" in r.stdout + r.stderr


def test_container_fmu_exposes_the_main_signals_and_matches_the_orchestrator(container, exported):
    _, _, runs = exported
    md = read_model_description(str(container))
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert {"psi", "psi_d", "delta", "u_bow", "tau_c"} <= outputs
    result = simulate_fmu(str(container), stop_time=80.0, step_size=0.01, output_interval=0.01,
                          output=["psi", "psi_d", "delta", "u_bow", "tau_c"])
    jac = plant(runs["jacobi"])
    n = min(len(result), len(jac["psi"]))
    # The container steps its FMUs in parallel mode: all from the previous values, like Jacobi.
    assert np.max(np.abs(result["psi"][:n] - jac["psi"][:n])) < SAME_MASTER_TOLERANCE
    assert result["psi_d"][-1] == pytest.approx(np.radians(-60))

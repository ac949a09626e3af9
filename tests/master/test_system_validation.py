"""`orchestrator validate` (and `run`) on broken system files: exit code 2, no traceback, and a
message naming the file, where in it, and what would be valid. One test per kind of error."""
from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
from pythonfmu import FmuBuilder

from fmu_harness import FMU_DIR, ROOT
from orchestrator.cli import main

SCENARIO = json.loads((ROOT / "ssp" / "scenario3.json").read_text())


def system_file(tmp_path: Path, edit=None, text: str | None = None) -> Path:
    doc = copy.deepcopy(SCENARIO)
    for comp in doc["components"]:
        comp["fmu"] = str(FMU_DIR / Path(comp["fmu"]).name)
    if edit:
        edit(doc)
    path = tmp_path / "system.json"
    path.write_text(text if text is not None else json.dumps(doc, indent=2))
    return path


def validate(path: Path, capsys, *extra) -> tuple[int, str]:
    code = main(["validate", str(path), *extra])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return code, captured.err


def connection(doc, start, end):
    return next(c for c in doc["connections"] if c["from"] == start and c["to"] == end)


def test_the_scenario_files_are_valid(capsys):
    for path in sorted((ROOT / "ssp").glob("*.json")):
        code, err = validate(path, capsys)
        assert code == 0, err
        assert "error" not in err


def test_the_scenario_files_are_what_the_generator_writes():
    import importlib.util
    spec = importlib.util.spec_from_file_location("make_scenarios", ROOT / "ssp" / "make_scenarios.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for name, text in module.files().items():
        assert (ROOT / "ssp" / name).read_text() == text, f"ssp/{name}: run python ssp/make_scenarios.py"


def test_json_syntax_error_gives_line_and_column(tmp_path, capsys):
    path = system_file(tmp_path, text='{"components": [\n  {"name": "plant",}\n]}')
    code, err = validate(path, capsys)
    assert code == 2
    assert f"{path}: line 2 column" in err and "invalid JSON" in err


def test_schema_error_names_the_json_path(tmp_path, capsys):
    def edit(doc):
        del doc["components"][1]["fmu"]
        doc["experiment"]["step"] = "fast"
        doc["components"][0]["paramters"] = {}
    code, err = validate(system_file(tmp_path, edit), capsys)
    assert code == 2
    assert "$.components[1]: 'fmu' is a required property" in err
    assert "$.experiment.step: 'fast' is not of type 'number'" in err
    assert "$.components[0]: Additional properties are not allowed ('paramters' was unexpected); valid keys:" in err


def test_malformed_endpoint_is_explained(tmp_path, capsys):
    code, err = validate(system_file(tmp_path, lambda d: d["connections"][0].update({"from": "plantpsi"})), capsys)
    assert code == 2
    assert "$.connections[0].from: 'plantpsi' is not of the form 'component.variable'" in err


def test_missing_fmu_says_how_to_build_it(tmp_path, capsys):
    def edit(doc):
        doc["components"][1]["fmu"] = str(tmp_path / "nowhere" / "SMC.fmu")
        doc["components"][2]["fmu"] = str(tmp_path / "Other.fmu")
    code, err = validate(system_file(tmp_path, edit), capsys)
    assert code == 2
    assert "$.components[1].fmu: FMU not found" in err and "python build_fmus.py" in err
    assert "$.components[2].fmu: FMU not found" in err and "a relative one is read from the system file's folder" in err


def test_unknown_component_suggests_the_nearest_name(tmp_path, capsys):
    code, err = validate(system_file(tmp_path, lambda d: d["connections"][0].update({"to": "controler.psi_d"})), capsys)
    assert code == 2
    assert "$.connections[0].to: unknown component 'controler' (did you mean 'controller'?)" in err


def test_unknown_variable_suggests_the_nearest_name(tmp_path, capsys):
    code, err = validate(system_file(tmp_path, lambda d: d["connections"][4].update({"from": "plant.pis"})), capsys)
    assert code == 2
    assert "$.connections[4].from: 'plant.pis': plant has no variable 'pis' (did you mean 'psi'" in err


@pytest.mark.parametrize("start, end, message", [
    ("plant.delta_cmd", "controller.psi", "'plant.delta_cmd' has causality input: a connection starts at an output"),
    ("plant.psi", "controller.tau_c", "'controller.tau_c' has causality output: a connection ends at an input"),
    ("plant.r", "controller.phi", "'controller.phi' has causality parameter: a connection ends at an input"),
])
def test_causality_mismatch(tmp_path, capsys, start, end, message):
    code, err = validate(system_file(tmp_path, lambda d: d["connections"].append({"from": start, "to": end})), capsys)
    assert code == 2
    assert message in err


def test_type_mismatch(tmp_path, capsys):
    def edit(doc):
        connection(doc, "allocator.delta_cmd", "plant.delta_cmd")["from"] = "allocator.iterations"
    code, err = validate(system_file(tmp_path, edit), capsys)
    assert code == 2
    assert "type mismatch: 'allocator.iterations' is Integer, 'plant.delta_cmd' is Real" in err


def test_unit_mismatch_is_refused_not_converted(tmp_path, capsys):
    def edit(doc):
        connection(doc, "controller.tau_c", "allocator.tau_c")["from"] = "plant.psi"
    code, err = validate(system_file(tmp_path, edit), capsys)
    assert code == 2
    assert "unit mismatch: 'plant.psi' is in rad, 'allocator.tau_c' in N.m; units are not converted" in err


def test_input_fed_twice(tmp_path, capsys):
    code, err = validate(system_file(tmp_path, lambda d: d["connections"].append(
        {"from": "plant.r", "to": "controller.psi_d_dot"})), capsys)
    assert code == 2
    assert "input 'controller.psi_d_dot' is fed twice (also by $.connections[1])" in err


def test_unconnected_inputs_are_a_warning_that_lists_them(tmp_path, capsys):
    def edit(doc):
        doc["connections"] = [c for c in doc["connections"] if not c["to"].startswith("controller.psi_d")]
    code, err = validate(system_file(tmp_path, edit), capsys)
    assert code == 0
    assert "warning:" in err and "controller: inputs not connected (they keep their start values): psi_d, psi_d_dot, psi_d_ddot" in err


def test_step_that_does_not_divide_the_interval(tmp_path, capsys):
    code, err = validate(system_file(tmp_path, lambda d: d["experiment"].update({"step": 0.03})), capsys)
    assert code == 2
    assert "$.experiment.step: step 0.03 s does not divide the interval 0..80 s" in err
    assert "valid are steps like" in err


def test_parameter_of_the_wrong_type_or_unknown_name(tmp_path, capsys):
    def edit(doc):
        doc["components"][1]["parameters"].update({"lambda": "fast", "lamda": 1.0, "switching": 3,
                                                   "tau_c": 1.0})
    code, err = validate(system_file(tmp_path, edit), capsys)
    assert code == 2
    assert "$.components[1].parameters.lambda: 'controller.lambda' is Real; 'fast' is a str" in err
    assert "$.components[1].parameters.lamda: controller has no variable 'lamda' (did you mean 'lambda'" in err
    assert "$.components[1].parameters.switching: 'controller.switching' is String; 3 is a int" in err
    assert "'controller.tau_c' has causality output: only parameters and inputs take values" in err


def test_set_on_the_command_line_is_checked_like_the_file(tmp_path, capsys):
    path = system_file(tmp_path)
    code = main(["run", str(path), "--no-build", "--set", "controler.lambda=2", "-o", str(tmp_path / "x.mcap")])
    err = capsys.readouterr().err
    assert code == 2 and "unknown component 'controler' (did you mean 'controller'?)" in err
    code = main(["run", str(path), "--no-build", "--set", "controller.lambda=abc", "-o", str(tmp_path / "x.mcap")])
    err = capsys.readouterr().err
    assert code == 2 and "'controller.lambda' is Real; 'abc' is a str" in err


@pytest.fixture(scope="module")
def feedthrough_fmu(tmp_path_factory):
    dest = tmp_path_factory.mktemp("feedthrough")
    return FmuBuilder.build_FMU(Path(__file__).resolve().parents[1] / "fixtures" / "Feedthrough.py", dest=dest)


def test_algebraic_loop_under_gauss_seidel_names_the_cycle(tmp_path, capsys, feedthrough_fmu):
    doc = {"components": [{"name": "a", "fmu": str(feedthrough_fmu)}, {"name": "b", "fmu": str(feedthrough_fmu)}],
           "connections": [{"from": "a.y", "to": "b.u"}, {"from": "b.y", "to": "a.u"}],
           "experiment": {"stop": 1.0, "step": 0.1}}
    path = tmp_path / "loop.json"
    path.write_text(json.dumps(doc))
    code, err = validate(path, capsys)
    assert code == 2
    assert "algebraic loop through direct feedthrough under Gauss-Seidel: a.y -> b.u -> b.y -> a.u -> a.y" in err
    doc["algorithm"] = {"type": "jacobi"}  # every input one step old: no loop to solve
    path.write_text(json.dumps(doc))
    code, err = validate(path, capsys)
    assert code == 0


def test_unreadable_file(tmp_path, capsys):
    code, err = validate(tmp_path / "missing.json", capsys)
    assert code == 2 and "cannot read the file" in err


def test_export_refuses_what_ssp_cannot_say(tmp_path, capsys):
    path = system_file(tmp_path, lambda d: d.update(events=[{"set": "plant.delta_cmd", "at": 1.0, "value": 0.1}]))
    assert main(["export-ssp", str(path), "-o", str(tmp_path / "x.ssp")]) == 2
    assert "$.events: SSP 1.0 has no way to say that an input changes at a time" in capsys.readouterr().err


def test_ssd_without_a_step_or_stop_time_is_explained(tmp_path, capsys):
    ssd = tmp_path / "SystemStructure.ssd"
    ssd.write_text('<?xml version="1.0"?><ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/'
                   'SystemStructureDescription" name="s" version="1.0"><ssd:System name="s"><ssd:Elements/>'
                   '</ssd:System><ssd:DefaultExperiment startTime="0"/></ssd:SystemStructureDescription>')
    code, err = validate(ssd, capsys)
    assert code == 2
    assert "ssd:DefaultExperiment: no stopTime" in err and "osp:FixedStepAlgorithm baseStepSize" in err
    broken = tmp_path / "broken.ssp"
    broken.write_bytes(b"not a zip")
    code, err = validate(broken, capsys)
    assert code == 2 and "not a zip archive" in err

"""What the build stamp records and what follows from it: an FMU built where the native layer
could not be had carries pythonfmu's binary, says so once, and is built again once the layer can
be had; a self-contained build is asked for and recorded as such."""
from __future__ import annotations

import json
import zipfile

import build_fmus
from components.fmukit import workarounds as native


def test_without_a_native_layer_it_says_so_once_and_builds_again_once_one_can_be_had(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(native, "prebuilt_native_layer", lambda *a: None)
    monkeypatch.setattr(native, "_compiler_and_headers", lambda: None)
    monkeypatch.setattr(native, "_said_no_native_layer", [])
    monkeypatch.setattr(build_fmus, "native_layer_available", lambda *a: False)
    built = build_fmus.build(tmp_path, ("Plant", "PID"), quiet=True)
    assert len(built) == 2
    said = [line for line in capsys.readouterr().err.splitlines() if "native layer" in line]
    assert len(said) == 1 and "keep pythonfmu's binary" in said[0] and "built again" in said[0], said
    stamp = json.loads((tmp_path / ".build-stamp.json").read_text())
    assert {stamp[n]["binary"] for n in ("Plant", "PID")} == {"pythonfmu"}
    with zipfile.ZipFile(tmp_path / "Plant.fmu") as z:
        names = z.namelist()
    assert "binaries/linux64/Plant.so" in names and "binaries/linux64/fmi2_python.so" not in names
    assert build_fmus.outdated(tmp_path, ("Plant", "PID")) == []  # nothing better can be had: current
    monkeypatch.setattr(build_fmus, "native_layer_available", lambda *a: True)
    assert build_fmus.outdated(tmp_path, ("Plant", "PID")) == ["Plant", "PID"]  # now it can: build again


def test_an_old_stamp_of_bare_hashes_is_built_again(tmp_path):
    build_fmus.build(tmp_path, ("PID",), quiet=True)
    stamp = json.loads((tmp_path / ".build-stamp.json").read_text())
    assert stamp["PID"]["binary"] == "native" and stamp["PID"]["runtime"] == "machine"
    (tmp_path / ".build-stamp.json").write_text(json.dumps({"PID": stamp["PID"]["source"]}))
    assert build_fmus.outdated(tmp_path, ("PID",)) == ["PID"]

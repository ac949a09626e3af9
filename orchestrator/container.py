"""The whole closed loop as one FMU, built by fmu-manipulation-toolbox's ``fmucontainer`` from a
JSON description generated from the system file (its SSP import drops parameter values).

Inside the container each component is an FMU named after its instance (``plant.fmu``, ...); its
links are the system's connections, its start values the system's parameters, and its outputs the
loop's main signals, named ``<component>.<variable>`` when two components share a name.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from .system import System

MAIN_SIGNALS = [("plant", "psi"), ("reference", "psi_d"), ("plant", "delta"), ("plant", "u_bow"),
                ("controller", "tau_c"), ("plant", "r"), ("plant", "U"), ("plant", "tau_act"),
                ("allocator", "delta_cmd"), ("allocator", "u_bow_cmd")]


def _start_value(component: str, name: str, value):
    """fmucontainer splits string start values at spaces (vector ports): write profile tables
    with commas, ``"0,30;30,-60"``, which the Reference FMU reads the same."""
    if not isinstance(value, str) or " " not in value.strip():
        return value
    if name.endswith(("_table", "_table_deg")):
        rows = [r.strip() for r in value.replace("\n", ";").split(";") if r.strip()]
        return ";".join(",".join(r.replace(",", " ").split()) for r in rows)
    raise RuntimeError(f"{component}.{name} = {value!r}: fmucontainer cannot take a string start value "
                       f"with spaces")


def description(system: System, mds: dict) -> dict:
    names = {c.name for c in system.components}
    outputs = []
    for comp, var in MAIN_SIGNALS:
        if comp in names and any(v.name == var for v in mds[comp].modelVariables):
            outputs.append([f"{comp}.fmu", var, var])
    return {
        "name": "container.fmu",
        "step_size": system.step,
        "auto_link": False, "auto_input": False, "auto_output": False,
        "fmu": [f"{c.name}.fmu" for c in system.components],
        "link": [[f"{c.start.component}.fmu", c.start.variable, f"{c.end.component}.fmu", c.end.variable]
                 for c in system.connections],
        "output": outputs,
        "start": [[f"{c.name}.fmu", k, _start_value(c.name, k, v)] for c in system.components
                  for k, v in c.parameters.items()],
    }


def _fmucontainer() -> str:
    exe = Path(sys.executable).with_name("fmucontainer")
    if exe.exists():
        return str(exe)
    found = shutil.which("fmucontainer")
    if found is None:
        raise RuntimeError("fmucontainer not found: pip install fmu-manipulation-toolbox")
    return found


def export_container(system: System, mds: dict, out: Path) -> Path:
    if system.events:
        raise RuntimeError("the container has no way to change an input at a time: remove the events")
    out = Path(out)
    with tempfile.TemporaryDirectory(prefix="orchestrator_container_") as tmp:
        tmp = Path(tmp)
        for comp in system.components:
            shutil.copy2(comp.fmu, tmp / f"{comp.name}.fmu")
        desc = tmp / "container.json"
        desc.write_text(json.dumps(description(system, mds), indent=1))
        r = subprocess.run([_fmucontainer(), "-fmu-directory", str(tmp), "-container", desc.name],
                           capture_output=True, text=True, cwd=tmp)
        built = tmp / "container.fmu"
        if r.returncode != 0 or not built.exists():
            raise RuntimeError(f"fmucontainer failed ({r.returncode}): {(r.stdout + r.stderr).strip()[-2000:]}")
        out.parent.mkdir(parents=True, exist_ok=True)
        _fix_model_description(built, out, mds)
    return out


def _fix_model_description(built: Path, out: Path, mds: dict) -> None:
    """Copy the container to ``out`` with two corrections to what fmucontainer 2.0 writes:

    - its outputs are initial="exact" yet listed in InitialUnknowns, which FMI 2.0 reserves for
      initial="approx"/"calculated" (fmpy's validation reports it): drop those entries;
    - it declares author "root" and license "Proprietary": take the embedded FMUs' own.
    """
    with zipfile.ZipFile(built) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        variables = root.find("ModelVariables").findall("ScalarVariable")
        initial = root.find("ModelStructure/InitialUnknowns")
        if initial is not None:
            for unknown in list(initial):
                v = variables[int(unknown.get("index")) - 1]
                if v.get("initial") == "exact":
                    initial.remove(unknown)
            if len(initial) == 0:
                root.find("ModelStructure").remove(initial)
        first = next(iter(mds.values()))
        for attr in ("author", "license"):
            if getattr(first, attr, None):
                root.set(attr, getattr(first, attr))
        with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in z.infolist():
                data = z.read(item)
                if item.filename == "modelDescription.xml":
                    data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
                dst.writestr(item, data)

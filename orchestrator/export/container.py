"""The whole closed loop as one FMU, built by fmu-manipulation-toolbox's ``fmucontainer`` from a
JSON description generated from the system file (its SSP import drops parameter values).

Inside the container each component is an FMU named after its instance (``plant.fmu``, ...); its
links are the system's connections, its start values the system's parameters, and its outputs the
system's ``output.signals`` (default: every output of every component), each named after its
variable, or ``<component>.<variable>`` where two components have an output of the same name.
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

from ..systems.model import System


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
    from ..systems.ssp import portable
    system = portable(system, mds)  # parameters without Strings where the FMUs' builder can say so
    chosen = []
    for c in system.components:
        for v in mds[c.name].modelVariables:
            wanted = (v.causality == "output" if not system.signals else
                      f"{c.name}.{v.name}" in system.signals or f"{c.name}.*" in system.signals)
            if wanted and v.type in ("Real", "Integer", "Boolean"):
                chosen.append((c.name, v.name))
    counts: dict[str, int] = {}
    for _, var in chosen:
        counts[var] = counts.get(var, 0) + 1
    outputs = [[f"{comp}.fmu", var, var if counts[var] == 1 else f"{comp}.{var}"] for comp, var in chosen]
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
        from ..provenance import distribution
        raise RuntimeError(f"fmucontainer (fmu-manipulation-toolbox) is not installed: pip install "
                           f"\"{distribution()}[container]\" (or pip install fmu-manipulation-toolbox)")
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

"""SSP 1.0: write a system as an ``.ssp`` archive that libcosim runs unchanged, and read back
``.ssp``/``.ssd`` files (at least everything ``export_ssp`` writes).

The archive holds ``SystemStructure.ssd`` and the FMUs under ``resources/``. Parameter values are
inline ``ssd:ParameterBindings``; every input, output and bound parameter has an
``ssd:Connector``. The communication step is written twice, once for each tool family that reads
one: an ``osp:FixedStepAlgorithm`` annotation of the ``DefaultExperiment`` (libcosim's convention)
and an ``oms:FixedStepMaster`` in the system's ``org.openmodelica`` annotation (OMSimulator's,
which must be the system's first annotation: OMSimulator reads only the first). Parameters are
written as the FMUs' builders rewrite them for tools that pass no String (builders.py
``portable_parameters``: the Reference's tables as numbers). The master algorithm and stepping
order, which SSP 1.0 cannot say, are kept in an annotation of this project's own, ignored by other
tools. libcosim's and OMSimulator's readers are literal about prefixes: the elements they read are
written ``ssd:``, ``ssc:``, ``ssv:``, ``osp:``, ``oms:``.
"""
from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from ..errors import Problems
from .archives import ArchiveRefused, unpack
from .model import Component, Connection, Endpoint, System

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "cosim": "https://github.com/auv-heading-cosim/ssp-annotations",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
MASTER_ANNOTATION = "org.auv-heading-cosim.master"
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def _q(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def _sub(parent, tag, **attrib):
    return ET.SubElement(parent, _q(tag), {k: str(v) for k, v in attrib.items()})


def _typed_value(parent, type_name: str, value) -> None:
    if type_name == "Real":
        _sub(parent, "ssv:Real", value=repr(float(value)))
    elif type_name in ("Integer", "Enumeration"):
        _sub(parent, "ssv:Integer", value=int(value))
    elif type_name == "Boolean":
        _sub(parent, "ssv:Boolean", value="true" if value else "false")
    else:
        _sub(parent, "ssv:String", value=str(value))


def ssd_document(system: System, mds: dict, sources: dict[str, str]) -> ET.ElementTree:
    """The SystemStructure.ssd of ``system``; ``sources`` maps components to archive paths."""
    problems = Problems(system.path)
    if system.events:
        problems.error("$.events", "SSP 1.0 has no way to say that an input changes at a time; "
                                   "remove the events to export this system")
    problems.raise_if_any()
    root = ET.Element(_q("ssd:SystemStructureDescription"), {"name": system.name, "version": "1.0"})
    sys_el = _sub(root, "ssd:System", name=system.name)
    elements = _sub(sys_el, "ssd:Elements")
    system = portable(system, mds)
    used_units: dict[str, object] = {}
    for comp in system.components:
        md = mds[comp.name]
        el = _sub(elements, "ssd:Component", name=comp.name, type="application/x-fmu-sharedlibrary",
                  source=sources[comp.name])
        connectors = _sub(el, "ssd:Connectors")
        for v in md.modelVariables:
            if v.causality in ("input", "output") or (v.causality == "parameter" and v.name in comp.parameters):
                c = _sub(connectors, "ssd:Connector", name=v.name, kind=v.causality)
                attrs = {"unit": v.unit} if v.type == "Real" and v.unit else {}
                _sub(c, f"ssc:{'Integer' if v.type == 'Enumeration' else v.type}", **attrs)
                if v.unit:
                    used_units[v.unit] = next((u for u in md.unitDefinitions if u.name == v.unit), None)
        if comp.parameters:
            types = {v.name: v.type for v in md.modelVariables}
            binding = _sub(_sub(el, "ssd:ParameterBindings"), "ssd:ParameterBinding")
            pset = _sub(_sub(binding, "ssd:ParameterValues"), "ssv:ParameterSet", version="1.0", name=comp.name)
            params = _sub(pset, "ssv:Parameters")
            for name, value in comp.parameters.items():
                _typed_value(_sub(params, "ssv:Parameter", name=name), types[name], value)
    connections = _sub(sys_el, "ssd:Connections")
    for conn in system.connections:
        _sub(connections, "ssd:Connection", startElement=conn.start.component, startConnector=conn.start.variable,
             endElement=conn.end.component, endConnector=conn.end.variable)
    annotations = _sub(sys_el, "ssd:Annotations")
    oms = _sub(_sub(_sub(annotations, "ssc:Annotation", type="org.openmodelica"), "oms:Annotations"),
               "oms:SimulationInformation")
    _sub(oms, "oms:FixedStepMaster", description="oms-ma", stepSize=repr(system.step), relativeTolerance="0.0001")
    annotation = _sub(annotations, "ssc:Annotation", type=MASTER_ANNOTATION)
    master = {"algorithm": system.algorithm}
    if system.order:
        master["order"] = " ".join(system.order)
    _sub(annotation, "cosim:Master", **master)
    if used_units:
        units = _sub(root, "ssd:Units")
        for name, unit in sorted(used_units.items()):
            u = _sub(units, "ssc:Unit", name=name)
            base = unit.baseUnit if unit is not None else None
            exps = {k: getattr(base, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")} if base else {}
            _sub(u, "ssc:BaseUnit", **{k: v for k, v in exps.items() if v})
    de = _sub(root, "ssd:DefaultExperiment", startTime=repr(system.start), stopTime=repr(system.stop))
    osp = _sub(_sub(de, "ssd:Annotations"), "ssc:Annotation", type="com.opensimulationplatform")
    _sub(_sub(osp, "osp:Algorithm"), "osp:FixedStepAlgorithm", baseStepSize=repr(system.step))
    ET.indent(root, space="  ")
    return ET.ElementTree(root)


def portable(system: System, mds: dict) -> System:
    """The system with each component's parameters as its FMU's builder writes them for tools
    that pass no String (unchanged where no builder says)."""
    from dataclasses import replace
    from ..builders import portable_parameters
    components = [replace(c, parameters=portable_parameters(c.fmu, c.parameters,
                                                            {v.name for v in mds[c.name].modelVariables}))
                  for c in system.components]
    return replace(system, components=components)


def export_ssp(system: System, mds: dict, out: Path) -> Path:
    """Write ``out`` (.ssp): the SSD and each distinct FMU once under resources/."""
    names: dict[Path, str] = {}
    for comp in system.components:
        if comp.fmu not in names:
            stem = comp.fmu.name
            taken = set(names.values())
            k = 1
            while f"resources/{stem}" in taken:
                stem = f"{comp.fmu.stem}_{k}{comp.fmu.suffix}"
                k += 1
            names[comp.fmu] = f"resources/{stem}"
    sources = {c.name: names[c.fmu] for c in system.components}
    tree = ssd_document(system, mds, sources)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staged = out.with_name(out.name + ".tmp")  # written whole, then moved into place
    with zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ET.tostring(tree.getroot(), encoding="UTF-8", xml_declaration=True))
        for path, arcname in names.items():
            z.write(path, arcname)
    os.replace(staged, out)
    return out


_EXTRACTED: list[tempfile.TemporaryDirectory] = []
MAX_SSD_BYTES = 64 * 2**20


def _extract(archive: Path) -> Path:
    tmp = tempfile.TemporaryDirectory(prefix="orchestrator_ssp_")
    _EXTRACTED.append(tmp)
    return unpack(archive, Path(tmp.name))


@atexit.register
def _cleanup() -> None:
    for tmp in _EXTRACTED:
        shutil.rmtree(tmp.name, ignore_errors=True)


def _float(text, where: str, problems: Problems) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        problems.error(where, f"{text!r} is not a number")
        problems.raise_if_any()


def _value(el, where, problems):
    for kind in ("Real", "Integer", "Boolean", "String", "Enumeration"):
        v = el.find(f"ssv:{kind}", NS)
        if v is not None:
            text = v.get("value", "")
            try:
                return {"Real": float, "Integer": int, "Enumeration": int, "String": str,
                        "Boolean": lambda s: s.strip().lower() in ("true", "1")}[kind](text)
            except ValueError:
                problems.error(where, f"{text!r} is not a valid {kind}")
                return None
    problems.error(where, "parameter without a value (expected ssv:Real, ssv:Integer, ssv:Boolean or ssv:String)")
    return None


def load_ssp(path: Path) -> System:
    """Read an .ssp archive or an .ssd file into a System (FMU sources resolved to files)."""
    path = Path(path)
    problems = Problems(path)
    if path.suffix.lower() == ".ssp":
        try:
            base = _extract(path)
        except ArchiveRefused as err:
            problems.error("$", f"{err}; an .ssp is a zip with SystemStructure.ssd at its root")
            problems.raise_if_any()
        ssd = base / "SystemStructure.ssd"
        if not ssd.is_file():
            problems.error("$", "the archive has no SystemStructure.ssd at its root")
            problems.raise_if_any()
    else:
        base, ssd = path.parent, path
    try:
        if ssd.stat().st_size > MAX_SSD_BYTES:
            problems.error("SystemStructure.ssd", f"{ssd.stat().st_size / 2**20:.0f} MB: a system description of "
                                                  f"more than {MAX_SSD_BYTES / 2**20:.0f} MB is refused")
            problems.raise_if_any()
        text = ssd.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        problems.error("SystemStructure.ssd", f"not UTF-8 text ({err}); SSP files are UTF-8 XML")
        problems.raise_if_any()
    except OSError as err:
        problems.error("SystemStructure.ssd", f"cannot read: {err}")
        problems.raise_if_any()
    try:
        root = ET.fromstring(text.encode())
    except ET.ParseError as err:
        problems.error(f"SystemStructure.ssd line {err.position[0]} column {err.position[1]}", f"invalid XML: {err}")
        problems.raise_if_any()
    sys_el = root.find("ssd:System", NS)
    if sys_el is None:
        problems.error("ssd:SystemStructureDescription", "no ssd:System element")
        problems.raise_if_any()
    components, connections = [], []
    for i, el in enumerate(sys_el.findall("ssd:Elements/ssd:Component", NS)):
        name, source = el.get("name"), el.get("source", "")
        where = f"ssd:Component[{i}] ({name})"
        if not name or not source:
            problems.error(f"ssd:Component[{i}]", "a component needs a name and a source (its FMU)")
            continue
        params = {}
        for p in el.findall("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                            "ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS):
            value = _value(p, f"{where}: parameter {p.get('name')}", problems)
            if value is not None:
                params[p.get("name")] = value
        for binding in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            if binding.get("source"):
                problems.error(where, f"parameter binding from a file ({binding.get('source')}) is not supported; "
                                      f"give the values inline (ssd:ParameterValues)")
        components.append(Component(name, (base / source).resolve(), source, params))
    for i, el in enumerate(sys_el.findall("ssd:Connections/ssd:Connection", NS)):
        try:
            connections.append(Connection(Endpoint(el.get("startElement"), el.get("startConnector")),
                                          Endpoint(el.get("endElement"), el.get("endConnector")), i))
        except TypeError:
            problems.error(f"ssd:Connection[{i}]", "needs startElement, startConnector, endElement, endConnector")
    de = root.find("ssd:DefaultExperiment", NS)
    start = _float(de.get("startTime", "0") if de is not None else "0", "ssd:DefaultExperiment startTime", problems)
    stop = (_float(de.get("stopTime"), "ssd:DefaultExperiment stopTime", problems)
            if de is not None and de.get("stopTime") else None)
    step_el = root.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    if stop is None:
        problems.error("ssd:DefaultExperiment", "no stopTime: the run needs an end")
    if step_el is None or step_el.get("baseStepSize") is None:
        problems.error("ssd:DefaultExperiment", "no communication step: add an osp:FixedStepAlgorithm "
                                                "baseStepSize annotation (type com.opensimulationplatform)")
    problems.raise_if_any()
    algorithm, order = "gauss-seidel", None
    for ann in sys_el.findall("ssd:Annotations/ssc:Annotation", NS):
        if ann.get("type") == MASTER_ANNOTATION:
            master = ann.find("cosim:Master", NS)
            if master is not None:
                algorithm = master.get("algorithm", algorithm)
                order = master.get("order").split() if master.get("order") else None
    if algorithm not in ("gauss-seidel", "jacobi"):
        problems.error("cosim:Master", f"algorithm {algorithm!r}: valid are 'gauss-seidel', 'jacobi'")
        problems.raise_if_any()
    return System(path=path, name=sys_el.get("name") or root.get("name") or path.stem, components=components,
                  connections=connections, start=start, stop=stop,
                  step=_float(step_el.get("baseStepSize"), "osp:FixedStepAlgorithm baseStepSize", problems),
                  algorithm=algorithm, order=order, source_text=text)

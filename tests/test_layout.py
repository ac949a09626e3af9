"""The layout's rule: the co-simulation master knows nothing about the vehicle."""
from __future__ import annotations

import ast
import re

from fmu_harness import ROOT

VEHICLE_PACKAGES = ("components", "auv_study", "build_fmus")
# Names of this vehicle's components and signals, as they would appear in code that knows them.
VEHICLE_WORDS = re.compile(r"\b(plant|rudder|bow|heading|psi|allocator|reference\.psi_d|AUV)\b", re.IGNORECASE)


def master_modules():
    return sorted((ROOT / "orchestrator").rglob("*.py"))


def test_no_module_of_the_master_imports_the_vehicle():
    for path in master_modules():
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            for name in names:
                assert name.split(".")[0] not in VEHICLE_PACKAGES, f"{path.relative_to(ROOT)} imports {name}"


def docstring_ids(tree) -> set[int]:
    """The ids of a module's docstring constants: what a string-constant check leaves out."""
    return {id(n.body[0].value) for n in ast.walk(tree)
            if isinstance(n, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef))
            and n.body and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}


def test_no_code_of_the_master_names_the_vehicle_s_signals():
    """String constants and names only (docstrings and comments may give examples)."""
    for path in master_modules():
        tree = ast.parse(path.read_text())
        docstrings = docstring_ids(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
                # The project's own distribution name and format identifiers are not the vehicle.
                text = re.sub(r"\S*auv-heading-cosim\S*", "", node.value)
                if "help" in text or "e.g." in text:  # command-line help gives examples
                    continue
                assert not VEHICLE_WORDS.search(text), f"{path.relative_to(ROOT)}: {text!r}"
            elif isinstance(node, ast.Name):
                assert not VEHICLE_WORDS.fullmatch(node.id), f"{path.relative_to(ROOT)}: name {node.id}"


# Packages of this project's FMUs and the project's own name: the master learns them from the
# builders' entry point and the package metadata (orchestrator/provenance.py), never a literal.
PROJECT_WORDS = re.compile(r"\b(piqp|scipy|pythonfmu|auv-heading-cosim|auv_heading_cosim)\b")
# The SSP annotations' namespace and type (systems/ssp.py) are a file format's identifiers, written
# in archives other tools read: they stay what they were.
FORMAT_IDENTIFIERS = ("https://github.com/auv-heading-cosim/ssp-annotations", "org.auv-heading-cosim.master")


def test_no_code_of_the_master_names_the_project_or_its_fmus_packages():
    for path in master_modules():
        tree = ast.parse(path.read_text())
        docstrings = docstring_ids(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings \
                    and node.value not in FORMAT_IDENTIFIERS:
                assert not PROJECT_WORDS.search(node.value), f"{path.relative_to(ROOT)}: {node.value!r}"


def test_the_versions_a_run_records_come_from_the_builders_and_the_metadata():
    """Independent: the builder module's own declaration and importlib's metadata."""
    from importlib.metadata import version
    import build_fmus
    from orchestrator import provenance
    v = provenance.worker_versions()
    for pkg in build_fmus.result_packages():
        assert v[pkg] == version(pkg), pkg
    assert provenance.distribution() == "auv-heading-cosim" and v["auv-heading-cosim"] == version("auv-heading-cosim")
    assert set(provenance.tool_versions()) >= set(build_fmus.result_packages()) | {"fmpy", "mcap", "python"}


# --- import circles ------------------------------------------------------------------------------
def import_graph(root) -> dict:
    """module -> the modules of the same tree it imports (at the top or in a function)."""
    def modname(p):
        parts = list(p.relative_to(root.parent).with_suffix('').parts)
        return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
    mods = {modname(p): p for p in root.rglob('*.py')}
    graph = {}
    for m, p in mods.items():
        pkg = m if p.name == '__init__.py' else m.rsplit('.', 1)[0]
        deps = set()
        for node in ast.walk(ast.parse(p.read_text())):
            targets = []
            if isinstance(node, ast.ImportFrom):
                base = pkg.split('.')[:len(pkg.split('.')) - (node.level - 1)] if node.level else []
                target = '.'.join(base + ([node.module] if node.module else [])) if node.level else (node.module or '')
                for a in node.names:
                    sub = f"{target}.{a.name}"
                    targets.append(sub if sub in mods else target)
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            deps |= {t for t in targets if t in mods and t != m}
        graph[m] = deps
    return graph
def import_cycles(graph) -> list:
    """The strongly connected groups of more than one module (Tarjan)."""
    index, low, stack, on, out, n = {}, {}, [], set(), [], [0]
    def strong(v):
        index[v] = low[v] = n[0]; n[0] += 1; stack.append(v); on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w); low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop(); on.discard(w); comp.append(w)
                if w == v: break
            if len(comp) > 1: out.append(sorted(comp))
    for v in graph:
        if v not in index: strong(v)
    return out


def test_no_package_has_modules_that_import_each_other():
    """Imports in functions count too: a circle is a circle even when it is deferred."""
    for tree in ("orchestrator", "components", "auv_study"):
        assert import_cycles(import_graph(ROOT / tree)) == [], tree


# --- one registry of the FMUs --------------------------------------------------------------------
def test_every_fmu_class_is_in_the_registry_and_every_entry_has_its_class():
    """Every ModelSlave class in components/fmus/ (one per module) is a registry entry, and back."""
    import importlib
    import inspect
    from components import registry
    from components.fmukit.slave import ModelSlave
    classes = {}
    for path in sorted((ROOT / "components" / "fmus").glob("*.py")):
        module = importlib.import_module(f"components.fmus.{path.stem}")
        for name, obj in vars(module).items():
            if inspect.isclass(obj) and issubclass(obj, ModelSlave) and obj.__module__ == module.__name__ \
                    and not name.startswith("_") and obj.__dict__.get("VARIABLES"):
                classes[name] = path.stem
    assert set(classes) == set(registry.NAMES)
    for entry in registry.FMUS:  # its module, and every test input and refusal names a variable it has
        assert classes[entry.name] == entry.module_name, entry.name
        names = {v.name for v in registry.fmu_class(entry.name).VARIABLES}
        assert set(entry.alone) | set(entry.exercise) | {entry.refused[0]} <= names, entry.name


def test_no_list_of_fmu_names_is_kept_by_hand_outside_the_registry():
    """A literal tuple, list, set or dict with three or more of the FMUs' names is a copy of the
    registry that a new FMU would be missing from (the registry's own file excepted)."""
    from components import registry
    names = set(registry.NAMES)
    found = []
    files = [p for tree in ("components", "orchestrator", "auv_study", "tests", "scripts", "benchmarks", "ssp")
             for p in sorted((ROOT / tree).rglob("*.py"))] + [ROOT / "build_fmus.py"]
    for path in files:
        if path.name == "registry.py" and path.parent.name == "components":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            items = node.keys if isinstance(node, ast.Dict) else \
                node.elts if isinstance(node, (ast.Tuple, ast.List, ast.Set)) else []
            strings = {n.value for n in items if isinstance(n, ast.Constant) and isinstance(n.value, str)}
            if len(strings & names) >= 3:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not found, found


# --- every parameter declared reaches the model --------------------------------------------------
def _model_state(model) -> str:
    """Everything a plain model holds (its parameters and state), as text, to compare two builds."""
    def walk(o, depth=0):
        if depth > 6:
            return repr(o)
        if hasattr(o, "__dict__") and not isinstance(o, type):
            return {k: walk(v, depth + 1) for k, v in sorted(vars(o).items()) if not callable(v)}
        if isinstance(o, (list, tuple)):
            return [walk(v, depth + 1) for v in o]
        if isinstance(o, dict):
            return {k: walk(v, depth + 1) for k, v in o.items()}
        return repr(o)
    return repr(walk(model))


def _tables(points: int) -> dict:
    """The Reference's numeric tables in use, 16 increasing points each (else they are ignored)."""
    values = {"heading_points": points, "speed_points": points}
    for prefix in ("heading", "speed"):
        for k in range(1, points + 1):
            values[f"{prefix}_time_{k}"] = 10.0 * k
            values[f"{prefix}_value_{k}"] = 0.1 * k
    return values


def test_every_real_parameter_an_fmu_declares_reaches_its_model():
    """A parameter in the variable table that make_model does not pass on is dropped silently.
    For every FMU and Real parameter: the model built with that parameter nudged differs from the
    model built with the defaults."""
    from components import registry
    from components.fmukit.variables import PARAMETER
    from components.fmus.reference import Reference

    def build(cls, **values):
        slave = cls(instance_name="probe", resources="/tmp", visible=False, logger=None)
        for name, value in ({**(_tables(16) if cls is Reference else {}), **values}).items():
            setattr(slave, name, value)
        return _model_state(slave.make_model())

    for name in registry.NAMES:
        cls = registry.fmu_class(name)
        reference = build(cls)
        dropped = []
        for v in cls.VARIABLES:
            if v.causality != PARAMETER or not isinstance(v.start, float):
                continue
            start = getattr(cls(instance_name="probe", resources="/tmp", visible=False, logger=None), v.name)
            if cls is Reference and v.name in _tables(16):
                start = _tables(16)[v.name]
            nudged = start * 1.01 + 1e-3 if start else 1e-3
            if v.max is not None and nudged > v.max:
                nudged = start * 0.99 - 1e-3
            if build(cls, **{v.name: nudged}) == reference:
                dropped.append(v.name)
        assert not dropped, (name, dropped)


# --- the three parts of components/ --------------------------------------------------------------
def _imports(path) -> set[str]:
    """Every module a file imports, absolute, relative ones resolved against components/."""
    package = list(path.relative_to(ROOT).with_suffix("").parts[:-1])
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - (node.level - 1)] if node.level else []
            out.add(".".join(base + ([node.module] if node.module else [])))
    return out


THIS_PROJECT = re.compile(r"\b(piqp|scipy|auv-heading-cosim|auv_heading_cosim|auv_components)")  # (it is built on pythonfmu)
FMI_MODULES = ("pythonfmu", "fmpy", "ctypes", "components.fmukit", "components.fmus")


def test_the_plain_models_import_no_fmi():
    for path in sorted((ROOT / "components" / "models").glob("*.py")):
        bad = {m for m in _imports(path) if m.startswith(FMI_MODULES)}
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def test_the_fmu_toolkit_knows_no_vehicle():
    """components/fmukit imports neither the models nor the FMU declarations, and names no vehicle."""
    for path in sorted((ROOT / "components" / "fmukit").glob("*.py")):
        bad = {m for m in _imports(path) if m.startswith(("components.models", "components.fmus", "components.registry"))}
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"
        tree = ast.parse(path.read_text())
        docstrings = docstring_ids(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
                assert not VEHICLE_WORDS.search(node.value) and not THIS_PROJECT.search(node.value), \
                    f"{path.relative_to(ROOT)}: {node.value!r}"

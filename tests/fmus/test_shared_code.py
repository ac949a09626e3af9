"""Which code each FMU runs when all are loaded in one process (pythonfmu shares same-named modules).

Each FMU bundles the files of components/ its module imports, under a name made from their hash
(one FMU, one hash). These tests load FMUs together and ask each instance which package and folder
it runs, and edit one file to see which FMUs are built again.
"""
from __future__ import annotations

import hashlib
import shutil
import zipfile
from pathlib import Path

import pytest

import build_fmus
from fmu_harness import ROOT, FmuUnderTest, fmu_path


def bundled_package(fmu: Path) -> tuple[str, str]:
    """(package name, sha256 of its sources) as found inside the FMU archive."""
    with zipfile.ZipFile(fmu) as z:
        names = [n for n in z.namelist() if n.startswith("resources/auv_components_") and n.endswith(".py")]
        package = names[0].split("/")[1]
        h = hashlib.sha256()
        for n in sorted(names):
            h.update(z.read(n))
    return package, h.hexdigest()


ONE_PROCESS = """
import json, sys
sys.path[:0] = [sys.argv[1], sys.argv[2]]
import build_fmus
from fmu_harness import ROOT, FmuUnderTest, fmu_path
instances = [FmuUnderTest(fmu_path(n), instance_name=n) for n in build_fmus.FMU_NAMES]
seen = []
for inst in instances:
    inst.initialize()
    seen.append((inst.md.modelName, inst.get("code_origin"), str(inst.unzipdir)))
print(json.dumps(seen))
for inst in instances:
    inst.close()
"""


def test_all_fmus_in_one_process_each_run_the_package_they_bundle():
    # In a fresh interpreter: in this one an earlier test may have imported the package from an
    # FMU unpacked into a folder since removed (fmpy's simulate_fmu), and a module stays imported.
    import json
    import subprocess
    import sys
    r = subprocess.run([sys.executable, "-c", ONE_PROCESS, str(ROOT), str(ROOT / "tests")],
                       capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    seen = json.loads(r.stdout.strip().splitlines()[-1])
    assert [model for model, _, _ in seen] == list(build_fmus.FMU_NAMES)
    for model, origin, unzipdir in seen:
        package, _ = bundled_package(fmu_path(model))
        name, folder = origin.split(":", 1)
        assert name == package
        # The folder is inside this FMU's own extraction, not another FMU's.
        assert Path(folder).resolve().is_relative_to(Path(unzipdir).resolve()) or \
            _same_sources(Path(folder), package, unzipdir)


def _same_sources(folder: Path, package: str, unzipdir: str) -> bool:
    """A folder of another FMU is acceptable only if it holds byte-identical sources."""
    own = Path(unzipdir) / "resources" / package
    return all((folder / p.relative_to(own)).read_bytes() == p.read_bytes() for p in own.rglob("*.py"))


IMPORTED = """
import json, sys
sys.path.insert(0, sys.argv[1])
import importlib
importlib.import_module("components.fmus." + sys.argv[2])
print(json.dumps(sorted(m.__file__ for n, m in sys.modules.items() if n.startswith("components.")
                        and getattr(m, "__file__", None))))
"""


def test_each_fmu_bundles_what_its_module_imports_under_the_hash_of_those_files():
    """The files in each FMU are those Python loads when it imports the FMU's module in a fresh
    interpreter (the independent measure of components/fmukit/sources.py's import walk)."""
    import json
    import subprocess
    import sys
    from components import registry
    src = build_fmus.components_dir()
    for entry in registry.FMUS:
        with zipfile.ZipFile(fmu_path(entry.name)) as z:
            files = {n.split("/", 2)[2] for n in z.namelist()
                     if n.startswith("resources/auv_components_") and n.endswith(".py")}
        run = subprocess.run([sys.executable, "-c", IMPORTED, str(ROOT), entry.module_name], capture_output=True,
                             text=True, timeout=120, check=True)
        loaded = {str(Path(f).resolve().relative_to(src)) for f in json.loads(run.stdout)}
        # (the checkout's top __init__.py imports the registry; the bundle's own is empty)
        assert files - {"__init__.py"} == loaded - {"__init__.py", "registry.py"}, entry.name
        package, _ = bundled_package(fmu_path(entry.name))
        assert package == build_fmus.package_name(build_fmus.BUNDLE_PREFIX, build_fmus.source_digest(entry.name))
    plant = {n for n in zipfile.ZipFile(fmu_path("Plant")).namelist() if n.endswith(".py")}
    assert not any(n.endswith(("/smc.py", "/allocation.py", "/registry.py")) for n in plant), plant


def test_an_edit_of_one_law_makes_only_the_fmus_that_use_it_outdated(tmp_path):
    src = tmp_path / "components"
    shutil.copytree(build_fmus.components_dir(), src, ignore=shutil.ignore_patterns("__pycache__", "prebuilt"))
    before = {n: build_fmus.source_digest(n, src) for n in build_fmus.FMU_NAMES}

    def changed_after(edit: str) -> set[str]:
        path = src / edit
        path.write_text(path.read_text() + "\n# an edit\n")
        now = {n: build_fmus.source_digest(n, src) for n in build_fmus.FMU_NAMES}
        out = {n for n in now if now[n] != before[n]}
        before.update(now)
        return out

    assert changed_after("models/smc.py") == {"SMC"}
    assert changed_after("models/pid.py") == {"PID"}
    assert changed_after("models/allocation.py") == {"Allocator", "RudderAllocator"}
    assert changed_after("models/planner.py") == {"Reference"}
    assert changed_after("fmus/allocators.py") == {"Allocator", "RudderAllocator"}
    assert changed_after("registry.py") == set()  # a new entry rebuilds nothing already built
    assert changed_after("models/physics.py") == set(build_fmus.FMU_NAMES)
    assert changed_after("fmukit/native/fmi2_python.c") == set(build_fmus.FMU_NAMES)  # every FMU's binary


def test_two_plants_built_from_different_sources_each_run_their_own_physics(tmp_path):
    # A variant of the components whose disturbance is a constant 5 N.m.
    src = tmp_path / "components"
    shutil.copytree(build_fmus.components_dir(), src, ignore=shutil.ignore_patterns("__pycache__"))
    plant_py = src / "models" / "plant.py"
    text = plant_py.read_text()
    original = "    return p.A_d * math.sin(2.0 * math.pi * t / p.T_d + p.phase_d)\n"
    assert original in text
    plant_py.write_text(text.replace(original, "    return 5.0\n"))
    build_fmus.build(tmp_path / "fmus", ("Plant",), src=src, quiet=True)
    variant_fmu = tmp_path / "fmus" / "Plant.fmu"
    assert bundled_package(variant_fmu)[0] != bundled_package(fmu_path("Plant"))[0]

    nominal = FmuUnderTest(fmu_path("Plant"), instance_name="nominal").initialize()
    variant = FmuUnderTest(variant_fmu, instance_name="variant").initialize()
    try:
        for fmu in (nominal, variant):
            fmu.step(1.0, delta_cmd=0.0, u_bow_cmd=0.0, U_cmd=0.4)
        assert nominal.get("tau_dist") == pytest.approx(0.7071067811865476)  # sin(2 pi / 8)
        assert variant.get("tau_dist") == 5.0
    finally:
        nominal.close()
        variant.close()

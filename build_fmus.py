"""Build the heading-loop FMUs from ``components/`` into ``fmus/`` with pythonfmu.

    python build_fmus.py [--dest DIR] [--force] [--self-contained] [NAME ...]      (in a checkout)
    python -m build_fmus [--dest DIR] [--force] [--self-contained] [NAME ...]      (installed)

In a checkout the FMUs go into its own ``fmus/``; installed from the wheel, into the user's cache
(``$XDG_CACHE_HOME/auv-heading-cosim/fmus``, else ``~/.cache/...``), never into site-packages.

Every FMU bundles the files of ``components`` its module needs (components/fmukit/sources.py)
under a name made from their hash, ``auv_components_<hash>`` (components/fmukit/workarounds.py says
why, with the other workarounds pythonfmu 0.7 needs): one FMU, one hash, so that an edit of one law
rebuilds only the FMUs that use it. A build is skipped when the FMU exists and its recorded hash is
current and it carries what is asked for (``--self-contained``: its own Python runtime,
components/fmukit/bundle.py) and the best binary this machine can give (the native layer, once it
can be had). This module is also the orchestrator's FMU builder for these names
(``names``, ``outdated``, ``build``; registered in pyproject.toml).
"""
from __future__ import annotations

import argparse
import fcntl
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from components import FMU_NAMES, registry
from components.fmukit.sources import files_digest, module_files
from components.fmukit.workarounds import (ENTRY_POINT, RUNTIME_FILE, add_bytecode, entry_module_name,
                                           install_native_layer, native_layer, native_layer_available,
                                           package_name)

HERE = Path(__file__).resolve().parent
STAMP = ".build-stamp.json"
PROJECT = "auv-heading-cosim"
BUNDLE_PREFIX = "auv_components"  # the bundled package: auv_components_<hash of its files>
MODEL_PACKAGES = ("numpy", "piqp")  # what the models import beyond the standard library


def in_checkout() -> bool:
    """Whether this module runs from a source checkout (its pyproject.toml beside it), not from
    an installed wheel (site-packages has none)."""
    return (HERE / "pyproject.toml").is_file() and (HERE / "components").is_dir()


def user_cache() -> Path:
    """Where an installed copy builds its FMUs: the XDG cache folder of this project."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / PROJECT / "fmus"


def default_dest() -> Path:
    """The FMU folder: the checkout's ``fmus/``, else the user's cache."""
    return HERE / "fmus" if in_checkout() else user_cache()


def command() -> str:
    """How a user calls this builder where it is."""
    return "python build_fmus.py" if in_checkout() else "python -m build_fmus"


def components_dir() -> Path:
    import components
    return Path(components.__file__).resolve().parent


def native_dir(src: Path) -> Path:
    return src / "fmukit" / "native"


def fmu_files(name: str, src: Path | None = None) -> list[Path]:
    """The Python files FMU ``name`` bundles: its module in components/fmus/ and what it imports."""
    return module_files(src or components_dir(), f"fmus.{registry.BY_NAME[name].module_name}")


def source_digest(name: str, src: Path | None = None) -> str:
    """Hash of what FMU ``name`` is built from: its Python files, the native layer's sources (its
    binary) and the pythonfmu version that wraps them."""
    import pythonfmu

    src = src or components_dir()
    native = sorted([*native_dir(src).glob("*.c"), *native_dir(src).glob("*.h")])
    return files_digest([*fmu_files(name, src), *native], src, f"pythonfmu {pythonfmu.__version__}")


def _read_stamp(dest: Path) -> dict:
    try:
        return json.loads((dest / STAMP).read_text())
    except (OSError, ValueError):
        return {}


# What the stamp records of each FMU: the sources' hash, the binary it carries ("native": this
# project's layer; "pythonfmu": pythonfmu's own, where the layer could not be had) and its runtime
# ("self-contained": its own Python in resources/python; "machine": the build machine's).
def _current(entry, digest: str, self_contained: bool, native: bool) -> bool:
    if not isinstance(entry, dict) or entry.get("source") != digest:
        return False
    if native and entry.get("binary") != "native":
        return False  # the native layer can be had now: build again with it
    return not self_contained or entry.get("runtime") == "self-contained"


def outdated(dest: Path, names=FMU_NAMES, src: Path | None = None, self_contained: bool = False) -> list[str]:
    """The FMUs in ``dest`` that are missing, were built from other sources, carry pythonfmu's
    binary where the native layer can now be had, or lack a runtime of their own when
    ``self_contained`` asks for one (a self-contained FMU serves where one is not asked for)."""
    stamp = _read_stamp(dest)
    native = native_layer_available()
    return [n for n in names if not (dest / f"{n}.fmu").is_file()
            or not _current(stamp.get(n), source_digest(n, src), self_contained, native)]


def build(dest: Path | None = None, names=FMU_NAMES, force: bool = False,
          src: Path | None = None, quiet: bool = False, self_contained: bool = False) -> list[Path]:
    """Build the named FMUs into ``dest`` (default: ``default_dest()``); return those (re)built.
    ``self_contained``: each with its own Python runtime (components/fmukit/bundle.py)."""
    dest = Path(dest) if dest is not None else default_dest()
    src = src or components_dir()
    unknown = [n for n in names if n not in FMU_NAMES]
    if unknown:
        raise SystemExit(f"build_fmus: unknown FMU {unknown}; valid names: {', '.join(FMU_NAMES)}")
    if self_contained:
        from components.fmukit.bundle import BundleError, shared_library
        try:
            shared_library()
        except BundleError as err:
            raise SystemExit(str(err)) from None
        if not native_layer_available():
            raise SystemExit("build_fmus: --self-contained needs the native layer (a self-contained runtime is "
                             "started by it), and this install has neither its prebuilt binaries nor a C "
                             "compiler with the Python headers to build them")
    try:
        dest.mkdir(parents=True, exist_ok=True)
        lock = open(dest / ".build.lock", "w")
    except OSError as err:
        where = "set XDG_CACHE_HOME to a writable folder or " if dest == user_cache() else ""
        raise SystemExit(f"build_fmus: cannot write the FMU folder {dest} ({err.strerror or err}): {where}pass "
                         f"--dest DIR") from None
    # One build at a time per folder (several runs may start at once): the others wait, then
    # find the FMUs current.
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return _build(dest, names, force, src, quiet, self_contained)


def _build(dest: Path, names, force: bool, src: Path, quiet: bool, self_contained: bool) -> list[Path]:
    from pythonfmu import FmuBuilder

    todo = list(names) if force else outdated(dest, names, src, self_contained)
    built = []
    with tempfile.TemporaryDirectory(prefix="auv_fmu_build_") as tmp:
        tmp = Path(tmp)
        native = native_layer(native_dir(src), tmp, quiet) if todo else None
        for name in todo:
            digest = source_digest(name, src)
            pkg = package_name(BUNDLE_PREFIX, digest)
            pkg_dir = tmp / name / pkg
            for path in fmu_files(name, src):
                (pkg_dir / path.relative_to(src)).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, pkg_dir / path.relative_to(src))
            (pkg_dir / "__init__.py").write_text(f'"""The files {name}.fmu runs, from components/."""\n')
            script = tmp / name / f"{entry_module_name(name, digest)}.py"
            module = f"fmus.{registry.BY_NAME[name].module_name}"
            script.write_text(ENTRY_POINT.format(name=name, pkg=pkg, module=module))
            target = dest / f"{name}.fmu"
            staged = tmp / "out" / f"{name}.fmu"
            FmuBuilder.build_FMU(script, dest=staged, project_files=[pkg_dir])
            if native is not None:
                install_native_layer(staged, name, *native, packages=MODEL_PACKAGES)
            add_bytecode(staged)
            note = ""
            if self_contained:
                from fmpy import read_model_description
                from components.fmukit.bundle import BundleError, add_runtime
                try:
                    bundle = add_runtime(staged, name, read_model_description(str(staged)).guid, RUNTIME_FILE)
                except BundleError as err:
                    raise SystemExit(str(err)) from None
                add_bytecode(staged, under="resources/python/site-packages/")
                note = (f" (self-contained: {staged.stat().st_size / 1e6:.1f} MB, packages "
                        f"{' '.join(bundle['packages']) or 'none'})")
            shutil.move(str(staged), str(target.with_suffix(".fmu.tmp")))
            os.replace(target.with_suffix(".fmu.tmp"), target)  # readers never see half an FMU
            built.append(target)
            stamp = _read_stamp(dest)
            stamp[name] = {"source": digest, "binary": "native" if native is not None else "pythonfmu",
                           "runtime": "self-contained" if self_contained else "machine"}
            (dest / STAMP).write_text(json.dumps(stamp, indent=1, sort_keys=True) + "\n")
            if not quiet:
                print(f"built {target}{note}", file=sys.stderr)
        # Forget what the builder imported from this folder: FMUs loaded later in this process
        # must import their own bundled copy, not a module whose files are gone.
        sys.path[:] = [p for p in sys.path if not p.startswith(str(tmp))]
        for module in [m for m, mod in sys.modules.items()
                       if str(getattr(mod, "__file__", None) or "").startswith(str(tmp))]:
            del sys.modules[module]
    return built


def names() -> tuple[str, ...]:
    """The FMUs this project builds (the orchestrator's builder interface, see pyproject.toml)."""
    return FMU_NAMES


def result_packages() -> tuple[str, ...]:
    """What these FMUs' results depend on besides the master (the builder interface): the models'
    numerics, the QP solver, the FMU runtime. A campaign's workers must have the client's versions;
    the log records them."""
    return ("numpy", "scipy", "piqp", "pythonfmu")


def portable_parameters(name: str, parameters: dict) -> dict:
    """``name``'s parameters without Strings, for tools that pass none (the builder interface's
    optional hook, used by the SSP export): the Reference's tables as its numeric twins."""
    from components.fmus.reference import portable_reference_parameters
    return portable_reference_parameters(parameters) if name == "Reference" else dict(parameters)


def builds_into(folder: Path) -> bool:
    """Only into this project's checkout, its user cache or a folder it made (one holding its
    stamp: `auv_study examples` makes DIR/fmus so); never site-packages: a system naming
    /elsewhere/Plant.fmu gets "FMU not found", not a folder made and an FMU built where nobody asked."""
    try:
        folder = Path(folder).resolve()
        return ((in_checkout() and folder.is_relative_to(HERE)) or folder == user_cache().resolve()
                or (folder / STAMP).is_file())
    except (OSError, ValueError):
        return False


def prepare_folder(dest: Path, copy_from: Path | None = None) -> list[str]:
    """Make ``dest`` a folder this builder builds into (its stamp), with the FMUs of ``copy_from``
    that are current copied in (no build needed for those); returns the names copied."""
    dest.mkdir(parents=True, exist_ok=True)
    stamp = _read_stamp(dest)
    copied = []
    if copy_from is not None and copy_from.resolve() != dest.resolve():
        theirs = _read_stamp(copy_from)
        for name in sorted(set(FMU_NAMES) - set(outdated(copy_from))):
            target = dest / f"{name}.fmu"
            shutil.copyfile(copy_from / f"{name}.fmu", target.with_suffix(".fmu.tmp"))
            os.replace(target.with_suffix(".fmu.tmp"), target)
            stamp[name] = theirs[name]
            copied.append(name)
    (dest / STAMP).write_text(json.dumps(stamp, indent=1, sort_keys=True) + "\n")
    return copied


def _runtime_record(fmu: Path) -> tuple[dict[str, list[str]], str | None]:
    """The FMU's resources/python-runtime.txt as {key: [values]}, or why it cannot be read."""
    import zipfile
    try:
        with zipfile.ZipFile(fmu) as z:
            text = z.read(f"resources/{RUNTIME_FILE}").decode()
    except (OSError, KeyError, zipfile.BadZipFile) as err:
        return {}, f"{fmu}: no resources/{RUNTIME_FILE} ({err}): built without the native layer?"
    record: dict[str, list[str]] = {}
    for line in text.splitlines():
        if line and not line.startswith("#") and "=" in line:
            key, value = line.split("=", 1)
            record.setdefault(key, []).append(value)
    return record, None


def check_runtime(fmu: Path) -> tuple[str, list[str]]:
    """How ``fmu`` runs in a host that is not Python on this machine, and what the machine lacks
    for it (empty: nothing)."""
    record, unreadable = _runtime_record(fmu)
    if unreadable:
        return "", [unreadable]
    version = record.get("version", ["?"])[0]
    if record.get("bundle") and not os.environ.get("FMU_PYTHON_LIBRARY"):
        return (f"in process, on its own Python {version} runtime (resources/{record['bundle'][0]}): needs no Python "
                f"on the machine", [])
    library = os.environ.get("FMU_PYTHON_LIBRARY") or record.get("library", [""])[0]
    home = os.environ.get("FMU_PYTHON_HOME") or record.get("home", [""])[0]
    paths = [p for p in os.environ.get("FMU_PYTHON_PATH", "").split(":") if p] + record.get("path", [])
    missing = []
    if not library or not Path(library).is_file():
        missing.append(f"libpython {version}: {library or '(none recorded)'} does not exist; set FMU_PYTHON_LIBRARY")
    if not (Path(home) / "lib" / f"python{version}" / "encodings").is_dir():
        missing.append(f"Python {version}'s standard library under {home}/lib/python{version}; set FMU_PYTHON_HOME")
    for pkg in record.get("packages", [""])[0].split():
        if not any((Path(p) / pkg).is_dir() for p in paths):
            missing.append(f"the package {pkg} in {':'.join(paths) or '(no path)'}; set FMU_PYTHON_PATH")
    return f"in process, on Python {version} from {library}", missing


def check_python_host(fmu: Path, python: str) -> tuple[str, list[str]]:
    """How ``fmu`` runs in a Python host ``python``, found by running it there: a bare ctypes host
    (components/fmukit/native/py_host.py) instantiates it and takes 10 steps, once as it is and once
    after importing numpy first, as fmpy does. (the FMU's own words for the way it ran, problems;
    no problems: it runs in both)."""
    import subprocess
    import tempfile
    from fmpy import extract, read_model_description
    host = native_dir(components_dir()) / "py_host.py"
    try:
        md = read_model_description(str(fmu))
    except Exception as err:
        return "", [f"cannot read the model description ({err})"]
    problems, ways = [], []
    with tempfile.TemporaryDirectory(prefix="auv_host_check_") as tmp:
        folder = extract(str(fmu), tmp)
        for extra, what in (([], "as it is"), (["--import", "numpy"], "after importing numpy, as fmpy does")):
            try:
                run = subprocess.run([python, str(host), folder, md.coSimulation.modelIdentifier, md.guid, *extra],
                                     capture_output=True, text=True, timeout=300)
            except (OSError, subprocess.TimeoutExpired) as err:
                return "", [f"cannot run {python} ({err})"]
            ways += [line[len("[mode] "):] for line in run.stderr.splitlines() if line.startswith("[mode] ")]
            if run.returncode != 0:
                said = [line.split("] ", 1)[-1] for line in run.stderr.splitlines()
                        if line.startswith("[") and not line.startswith("[mode] ")]
                problems.append(f"{what}: " + (said[-1] if said else run.stderr.strip()[-300:] or "refused"))
    return "; ".join(dict.fromkeys(ways)), problems


def main(argv: list[str] | None = None) -> int:
    # The help of the copy that runs: a checkout's (build_fmus.py, into fmus/) or an install's
    # (python -m build_fmus, into the user's cache).
    where = "this checkout's fmus/" if in_checkout() else "the user's cache"
    parser = argparse.ArgumentParser(
        prog=command(), formatter_class=argparse.RawDescriptionHelpFormatter,
        description=f"Build the heading-loop FMUs from components/ into {where} ({default_dest()}) with pythonfmu; "
                    f"an FMU is built again only when it is missing, its sources changed, or it lacks what is asked "
                    f"for.\n\n    {command()} [--dest DIR] [--force] [--self-contained] [NAME ...]")
    parser.add_argument("--check-runtime", nargs="+", type=Path, metavar="FMU",
                        help="say how these FMUs run in a host that is not Python on this machine, or what it lacks "
                             "(with --host-python: in that Python host)")
    parser.add_argument("--host-python", metavar="PATH",
                        help="with --check-runtime: run each FMU in this Python, as a Python host (fmpy, "
                             "OMSimulator's venv) would, and say what happened")
    parser.add_argument("names", nargs="*", default=list(FMU_NAMES), help="FMUs to build (default: all)")
    parser.add_argument("--dest", type=Path, default=None,
                        help=f"output folder (default: {default_dest()})")
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")
    parser.add_argument("--self-contained", action="store_true",
                        help="each FMU with its own Python runtime in resources/python (its libpython, the "
                             "standard library it imports, the packages it imports): runs in hosts that have "
                             "no Python or another one (docs/interop.md)")
    args = parser.parse_args(argv)
    if args.check_runtime and args.host_python:
        checked = {fmu: check_python_host(fmu, args.host_python) for fmu in args.check_runtime}
        for fmu, (way, said) in checked.items():
            print(f"{fmu}: " + (f"runs in the Python host {args.host_python}: {way}" if not said else
                                f"in the Python host {args.host_python}: " + "; ".join(said)))
        return 1 if any(said for _, said in checked.values()) else 0
    if args.check_runtime:
        checked = {fmu: check_runtime(fmu) for fmu in args.check_runtime}
        for fmu, (way, missing) in checked.items():
            print(f"{fmu}: " + (f"ready for any FMI host that is not Python on this machine: {way} (a Python host: "
                                "--host-python PATH)" if not missing else "this machine lacks " + "; ".join(missing)))
        return 1 if any(missing for _, missing in checked.values()) else 0
    dest = args.dest or default_dest()
    built = build(dest, tuple(args.names), force=args.force, self_contained=args.self_contained)
    if not built:
        print(f"FMUs in {dest} are up to date", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

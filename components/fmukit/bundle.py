"""A self-contained FMU's own Python runtime (``build_fmus.py --self-contained``; docs/interop.md,
"Self-contained FMUs").

What goes in is measured, not listed: the staged FMU runs in a bare Python host of the build
interpreter (``native/py_host.py`` under ``python -I -S``, so that nothing of the host's own
site-packages is on its path), ten steps, and reports every module it imported and every shared
library it mapped. Into ``resources/python/`` then go:

- ``lib/libpython3.X.so.1.0``: the build interpreter's shared library;
- ``lib/python3X.zip``: bytecode of the standard-library modules it imported, and of the whole
  ``encodings`` package (the codec a host's locale names is looked up at start), as CPython's
  embeddable distribution ships its standard library;
- ``lib/python3.X/lib-dynload/``: the standard library's extension modules it imported;
- ``site-packages/``: the files of the packages it imported (numpy and piqp for the allocators,
  none for the others) and the shared libraries those load (``numpy.libs``);
- ``lib/deps/``: the other shared libraries it mapped, except glibc's and the C++ runtime, which
  every Linux has (the libraries manylinux wheels may assume), loaded before libpython.
The interpreter's own libraries lose their debug sections on the way (``strip --strip-debug``).

The loader (native/fmi2_loader.c) starts that runtime isolated from the machine when the host
process has no Python (``fmu_python_start_isolated``); in a Python host of the same minor version
the bundle's folders come after the host's own path.
"""
from __future__ import annotations

import importlib.util
import io
import json
import marshal
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

BUNDLE = "python"  # resources/python
VERSION = f"{sys.version_info.major}.{sys.version_info.minor}"
ZIP_NAME = f"python{sys.version_info.major}{sys.version_info.minor}.zip"
DYNLOAD = f"lib/python{VERSION}/lib-dynload"
# Libraries every Linux has (glibc and the GCC runtimes): never bundled, as manylinux wheels assume.
SYSTEM_LIBRARIES = ("linux-vdso", "ld-linux", "libc.so", "libm.so", "libpthread.so", "libdl.so", "librt.so",
                    "libutil.so", "libresolv.so", "libnsl.so", "libgcc_s.so", "libstdc++.so")
PY_HOST = Path(__file__).resolve().parent / "native" / "py_host.py"


class BundleError(RuntimeError):
    """The build interpreter cannot give a self-contained runtime; the message says what is needed."""


def shared_library() -> Path:
    """The build interpreter's libpython, or BundleError saying what a self-contained build needs."""
    libdir = Path(sysconfig.get_config_var("LIBDIR") or "")
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and ".so" in name and (libdir / name).is_file():
            return (libdir / name).resolve()
    raise BundleError(
        f"build_fmus: --self-contained needs a Python built with its shared library (--enable-shared), and "
        f"{sys.executable} (Python {VERSION}) has none (LDLIBRARY={sysconfig.get_config_var('LDLIBRARY')!r} in "
        f"{libdir}). Build the FMUs with such a Python: pyenv's (PYTHON_CONFIGURE_OPTS=--enable-shared), the "
        f"python.org builds, or a distribution's python{VERSION} with its libpython{VERSION} package")


def measure(folder: Path, model_identifier: str, guid: str) -> dict:
    """What the unpacked FMU in ``folder`` imports and maps in a bare Python host of this
    interpreter, ten steps long: {"modules": [[name, file]], "libraries": [path]}."""
    with tempfile.TemporaryDirectory(prefix="auv_fmu_measure_") as tmp:
        report = Path(tmp) / "imported.json"
        run = subprocess.run([sys.executable, "-I", "-S", str(PY_HOST), str(folder), model_identifier, guid,
                              "--dump-modules", str(report)], capture_output=True, text=True, timeout=300)
        if run.returncode != 0 or not report.is_file():
            raise BundleError(f"build_fmus: {model_identifier} did not run in a bare Python host while its "
                              f"imports were measured: {run.stderr.strip()[-1500:]}")
        return json.loads(report.read_text())


def cpu_variant_base(extension: str) -> str:
    """An extension module's name without a CPU-feature suffix: piqp_python_avx512 -> piqp_python."""
    return re.sub(r"_(avx\d*\w*|sse\d*\w*|fma\w*|neon\w*)$", "", extension.split(".", 1)[0])


def _is_system(library: str) -> bool:
    return Path(library).name.startswith(SYSTEM_LIBRARIES)


def _pyc(source: Path, name: str) -> bytes:
    """Bytecode of ``source`` as a sourceless .pyc: an unchecked hash-based one (flags 1, PEP 552),
    since no source is there to compare with."""
    code = compile(source.read_bytes(), name, "exec", dont_inherit=True)
    return importlib.util.MAGIC_NUMBER + (1).to_bytes(4, "little") + bytes(8) + marshal.dumps(code)


def plan(imported: dict, own: Path) -> dict:
    """Which file goes where in the bundle, from what the FMU imported and mapped (``own``: the
    unpacked FMU, whose files it carries already). {"zip": {member: source}, "files": {dest: source},
    "preload": [dest], "packages": [name]}."""
    stdlib = Path(sysconfig.get_paths()["stdlib"]).resolve()
    dynload = stdlib / "lib-dynload"
    sites = {Path(p).resolve() for p in (sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"])}
    own = own.resolve()
    zipped: dict[str, Path] = {}
    files: dict[str, Path] = {}
    preload: list[str] = []
    packages: set[str] = set()

    def place(path: Path) -> bool:
        """Put ``path`` where it belongs; False if it is of none of the interpreter's folders."""
        if path.is_relative_to(own):
            return True
        if path.is_relative_to(dynload):
            files[f"{DYNLOAD}/{path.relative_to(dynload)}"] = path
        elif path.is_relative_to(stdlib):
            if path.suffix == ".py":
                zipped[str(path.relative_to(stdlib).with_suffix(".pyc"))] = path
        else:
            site = next((s for s in sites if path.is_relative_to(s)), None)
            if site is None:
                return False
            relative = path.relative_to(site)
            files[f"site-packages/{relative}"] = path
            if not relative.parts[0].endswith((".libs", ".dist-info")):
                packages.add(relative.parts[0].split(".")[0])
            # The packages' own __init__.py (a package may replace its __file__: piqp's becomes the
            # extension it chose), and the builds of an extension for other CPUs, among which a
            # package chooses at import (piqp_python, _avx2, _avx512: this CPU's may not be theirs).
            for folder in path.parents:
                if folder == site:
                    break
                if (folder / "__init__.py").is_file():
                    files[f"site-packages/{(folder / '__init__.py').relative_to(site)}"] = folder / "__init__.py"
            if ".cpython-" in path.name:
                base = cpu_variant_base(path.name)
                for other in path.parent.glob("*.cpython-*.so"):
                    if cpu_variant_base(other.name) == base:
                        files[f"site-packages/{other.relative_to(site)}"] = other
        return True

    for _, file in imported["modules"]:
        if file:
            place(Path(file).resolve())
    for source in (stdlib / "encodings").glob("*.py"):
        place(source)
    library = shared_library()
    for mapped in imported["libraries"]:
        path = Path(mapped).resolve()
        if path == library or _is_system(mapped) or not path.is_file():
            continue
        if not place(path):
            # another library of the machine's (libffi for ctypes, liblzma, ...): loaded first
            dest = f"lib/deps/{path.name}"
            files[dest] = path
            preload.append(dest)
    files[f"lib/{library.name}"] = library
    return {"zip": zipped, "files": files, "preload": sorted(preload), "packages": sorted(packages),
            "library": f"lib/{library.name}"}


def _without_debug_info(library: Path, tmp: Path) -> bytes:
    """The interpreter's own libraries without their debug sections (libpython: 23 -> 6.5 MB here),
    where binutils' strip is on the machine; else as they are. Code and symbols are unchanged."""
    if library.suffix != ".so" and ".so." not in library.name or shutil.which("strip") is None:
        return library.read_bytes()
    copy = tmp / "stripped.so"
    shutil.copyfile(library, copy)
    done = subprocess.run(["strip", "--strip-debug", str(copy)], capture_output=True)
    return copy.read_bytes() if done.returncode == 0 else library.read_bytes()


def stdlib_zip(members: dict[str, Path]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        for member, source in sorted(members.items()):
            z.writestr(member, _pyc(source, member[:-1]))
    return buffer.getvalue()


def runtime_record(bundle: dict, record: str) -> str:
    """resources/python-runtime.txt of a self-contained FMU: the bundle's lines, and of the build
    machine only what the override variables use (its folders are not searched)."""
    from importlib.metadata import PackageNotFoundError, version
    kept = [line for line in record.splitlines()
            if not line.startswith(("path=", "packages=", "package_version="))]
    lines = kept + [f"packages={' '.join(bundle['packages'])}", f"bundle={BUNDLE}",
                    f"bundle_library={bundle['library']}",
                    f"bundle_path=lib/{ZIP_NAME}", f"bundle_path={DYNLOAD}", "bundle_path=site-packages"]
    lines += [f"preload={p}" for p in bundle["preload"]]
    for pkg in bundle["packages"]:
        try:
            lines.append(f"package_version={pkg}={version(pkg)}")
        except PackageNotFoundError:
            pass
    return "\n".join(lines) + "\n"


def add_runtime(fmu: Path, model_identifier: str, guid: str, runtime_file: str) -> dict:
    """Put a Python runtime measured for ``fmu`` (a staged FMU with the native layer) into its
    resources/; return what went in (``plan``'s result with the sizes)."""
    shared_library()  # refuse before measuring anything
    with tempfile.TemporaryDirectory(prefix="auv_fmu_bundle_") as tmp:
        folder = Path(tmp) / "unpacked"
        with zipfile.ZipFile(fmu) as z:
            z.extractall(folder)
        bundle = plan(measure(folder, model_identifier, guid), folder)
        record = (folder / "resources" / runtime_file).read_text()
        staged = fmu.with_suffix(".bundling")
        with zipfile.ZipFile(fmu) as old, zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as new:
            for item in old.infolist():
                if item.filename != f"resources/{runtime_file}":
                    new.writestr(item, old.read(item))
            new.writestr(f"resources/{runtime_file}", runtime_record(bundle, record))
            new.writestr(f"resources/{BUNDLE}/lib/{ZIP_NAME}", stdlib_zip(bundle["zip"]))
            for dest, source in sorted(bundle["files"].items()):
                info = zipfile.ZipInfo.from_file(source, f"resources/{BUNDLE}/{dest}")
                info.compress_type = zipfile.ZIP_DEFLATED
                new.writestr(info, _without_debug_info(source, Path(tmp)) if dest.startswith("lib/")
                             else source.read_bytes())
        os.replace(staged, fmu)
    bundle["unpacked_bytes"] = sum(p.stat().st_size for p in bundle["files"].values())
    return bundle

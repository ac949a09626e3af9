"""Build the heading-loop FMUs from ``components/`` into ``fmus/`` with pythonfmu.

    python build_fmus.py [--dest fmus] [--force] [NAME ...]

Every FMU bundles the whole ``components`` package under a name made from a hash of its sources,
``auv_components_<hash>`` (components/pythonfmu_workarounds.py says why, with the other
workarounds pythonfmu 0.7 needs). A build is skipped when the FMU exists and its recorded source
hash is current. This module is also the orchestrator's FMU builder for these names
(``names``, ``outdated``, ``build``; registered in pyproject.toml).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
import tempfile
from pathlib import Path

from components import FMU_NAMES
from components.pythonfmu_workarounds import (ENTRY_POINT, compile_native_layer, entry_module_name,
                                              install_native_layer, package_name)

HERE = Path(__file__).resolve().parent
STAMP = ".build-stamp.json"


def components_dir() -> Path:
    import components
    return Path(components.__file__).resolve().parent


def source_files(src: Path) -> list[Path]:
    return sorted(p for p in src.glob("*.py")) + sorted((src / "native").glob("*.c"))


def source_digest(src: Path | None = None) -> str:
    """Hash of the component sources and of the pythonfmu version that wraps them."""
    import pythonfmu

    src = src or components_dir()
    h = hashlib.sha256(f"pythonfmu {pythonfmu.__version__}\n".encode())
    for path in source_files(src):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def _read_stamp(dest: Path) -> dict:
    try:
        return json.loads((dest / STAMP).read_text())
    except (OSError, ValueError):
        return {}


def outdated(dest: Path, names=FMU_NAMES, src: Path | None = None) -> list[str]:
    """The FMUs in ``dest`` that are missing or were built from other sources."""
    digest = source_digest(src)
    stamp = _read_stamp(dest)
    return [n for n in names if not (dest / f"{n}.fmu").is_file() or stamp.get(n) != digest]


def build(dest: Path = HERE / "fmus", names=FMU_NAMES, force: bool = False,
          src: Path | None = None, quiet: bool = False) -> list[Path]:
    """Build the named FMUs into ``dest``; return the paths of those (re)built."""
    from pythonfmu import FmuBuilder

    src = src or components_dir()
    unknown = [n for n in names if n not in FMU_NAMES]
    if unknown:
        raise SystemExit(f"build_fmus: unknown FMU {unknown}; valid names: {', '.join(FMU_NAMES)}")
    dest.mkdir(parents=True, exist_ok=True)
    todo = list(names) if force else outdated(dest, names, src)
    digest = source_digest(src)
    pkg = package_name(digest)
    built = []
    with tempfile.TemporaryDirectory(prefix="auv_fmu_build_") as tmp:
        tmp = Path(tmp)
        pkg_dir = tmp / pkg
        pkg_dir.mkdir()
        for path in source_files(src):
            if path.suffix == ".py":
                shutil.copy2(path, pkg_dir / path.name)
        native = compile_native_layer(src / "native", tmp, quiet)
        for name in todo:
            script = tmp / f"{entry_module_name(name, digest)}.py"
            script.write_text(ENTRY_POINT.format(name=name, pkg=pkg))
            target = dest / f"{name}.fmu"
            FmuBuilder.build_FMU(script, dest=target, project_files=[pkg_dir])
            if native is not None:
                install_native_layer(target, name, *native)
            built.append(target)
            stamp = _read_stamp(dest)
            stamp[name] = digest
            (dest / STAMP).write_text(json.dumps(stamp, indent=1, sort_keys=True) + "\n")
            if not quiet:
                print(f"built {target}", file=sys.stderr)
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("names", nargs="*", default=list(FMU_NAMES), help="FMUs to build (default: all)")
    parser.add_argument("--dest", type=Path, default=HERE / "fmus", help="output folder (default: fmus/)")
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")
    args = parser.parse_args(argv)
    built = build(args.dest, tuple(args.names), force=args.force)
    if not built:
        print(f"FMUs in {args.dest} are up to date", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The files an FMU needs, and their hash: one FMU, one hash, so that an edit rebuilds only the
FMUs whose module imports the edited file (directly or through another).

A model package is a folder of modules that import each other relatively (``from ..models.smc
import ...``); an FMU's module is one of them. ``module_files`` follows its relative imports, at
any depth and inside functions too, and adds each subpackage's ``__init__.py`` on the way (Python
runs it on import). The package's own ``__init__.py`` is not bundled: the builder writes an empty
one, so that what the project's top level imports (its registry, its builders) stays out.
"""
from __future__ import annotations

import ast
import functools
import hashlib
from pathlib import Path


def _stat_key(path: Path) -> tuple:
    st = path.stat()
    return str(path), st.st_mtime_ns, st.st_size


# A builder asks about every FMU at each run, and the FMUs share most files: each file is read and
# parsed once per version of it (its path, mtime and size), not once per FMU.
@functools.lru_cache(maxsize=512)
def _relative_imports(path: str, mtime_ns: int, size: int) -> tuple:
    """(level, module, names) of each relative import in the file, at any depth."""
    return tuple((node.level, node.module, tuple(a.name for a in node.names))
                 for node in ast.walk(ast.parse(Path(path).read_text(), path))
                 if isinstance(node, ast.ImportFrom) and node.level > 0)


@functools.lru_cache(maxsize=512)
def _content(path: str, mtime_ns: int, size: int) -> bytes:
    return Path(path).read_bytes()


def _resolve(package_dir: Path, dotted: str) -> Path | None:
    """The file of the module ``dotted`` (relative to the package), or None if it is not one."""
    base = package_dir.joinpath(*dotted.split(".")) if dotted else package_dir
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return None


def _dotted(package_dir: Path, path: Path) -> str:
    parts = list(path.relative_to(package_dir).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def module_files(package_dir: Path, module: str) -> list[Path]:
    """The package's files ``module`` (dotted, relative to the package: ``fmus.smc``) needs."""
    package_dir = Path(package_dir)
    first = _resolve(package_dir, module)
    if first is None:
        raise FileNotFoundError(f"{package_dir}: no module {module!r}")
    seen: set[Path] = set()
    todo = [first]
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        dotted = _dotted(package_dir, path)
        parts = dotted.split(".") if dotted else []
        # its package, for relative imports; and the __init__.py of every subpackage above it
        package = parts if path.name == "__init__.py" else parts[:-1]
        for depth in range(1, len(package) + 1):
            todo.append(package_dir.joinpath(*package[:depth], "__init__.py"))
        for level, module, names in _relative_imports(*_stat_key(path)):
            if level - 1 > len(package):
                raise ImportError(f"{path}: 'from {'.' * level}{module or ''}' leaves the package")
            base = package[:len(package) - (level - 1)]
            target = ".".join(base + ([module] if module else []))
            for name in names:  # "from . import x": x may be a module
                sub = _resolve(package_dir, f"{target}.{name}" if target else name)
                if sub is not None:
                    todo.append(sub)
            found = _resolve(package_dir, target)
            if found is not None:
                todo.append(found)
    return sorted(p for p in seen if p != package_dir / "__init__.py")


def files_digest(files, root: Path, salt: str = "") -> str:
    """sha256 of ``salt`` and each file's path (relative to ``root``) and bytes."""
    h = hashlib.sha256(salt.encode() + b"\n")
    for path in sorted(files):
        h.update(str(Path(path).relative_to(root)).encode() + b"\0" + _content(*_stat_key(Path(path))) + b"\0")
    return h.hexdigest()

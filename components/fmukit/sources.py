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
import hashlib
from pathlib import Path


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
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if not isinstance(node, ast.ImportFrom) or node.level == 0:
                continue
            if node.level - 1 > len(package):
                raise ImportError(f"{path}: 'from {'.' * node.level}{node.module or ''}' leaves the package")
            base = package[:len(package) - (node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else []))
            for alias in node.names:  # "from . import x": x may be a module
                sub = _resolve(package_dir, f"{target}.{alias.name}" if target else alias.name)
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
        h.update(str(Path(path).relative_to(root)).encode() + b"\0" + Path(path).read_bytes() + b"\0")
    return h.hexdigest()

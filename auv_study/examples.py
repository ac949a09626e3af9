"""The scenario and campaign files this project ships: ``ssp/`` in a checkout, the same files as
``auv_study/ssp`` in the wheel (pyproject.toml maps one onto the other).

``write(DIR)`` copies them into DIR (``python -m auv_study examples -o DIR``) with each component's
``fmu`` at ``fmus/<name>.fmu``, relative to the file: DIR carries its FMUs, so it can be moved and
does not depend on where the user's cache is (XDG_CACHE_HOME). ``DIR/fmus`` is made a folder the
builder builds into, with the FMUs already current in build_fmus.default_dest() copied in, so that
``python -m orchestrator run DIR/scenario3.json`` runs at once or builds the rest on first use.
Campaign files keep their relative ``system`` paths.

Writing again over DIR replaces only the files it wrote and nobody changed since
(``DIR/.examples.json`` records their hashes); a file the user edited is kept and named, unless
``force``.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path

import build_fmus

CAMPAIGNS = "campaigns"
FMU_FOLDER = "fmus"
RECORD = ".examples.json"  # relative path -> sha256 of the text written there


def source() -> Path:
    """The folder of the shipped files."""
    if build_fmus.in_checkout():
        return build_fmus.HERE / "ssp"
    return Path(str(files("auv_study") / "ssp"))


@dataclass
class Written:
    files: list[Path] = field(default_factory=list)  # written (or already the same)
    kept: list[Path] = field(default_factory=list)   # edited by the user since: left as they are
    fmus_copied: list[str] = field(default_factory=list)


def write(dest: Path, fmu_dir: Path | None = None, force: bool = False) -> Written:
    """The system files into ``dest``, the campaign files into ``dest/campaigns``. ``fmu_dir``:
    the components' FMUs there (absolute paths) instead of in ``dest/fmus``."""
    dest, src = Path(dest), source()
    out = Written()
    if fmu_dir is None:
        out.fmus_copied = build_fmus.prepare_folder(dest / FMU_FOLDER, copy_from=build_fmus.default_dest())
    record = _read_record(dest)
    texts: dict[Path, str] = {}
    for path in sorted(src.glob("*.json")):
        doc = json.loads(path.read_text())
        doc.pop("$schema", None)  # relative to the checkout; the copy is checked by the orchestrator
        for component in doc.get("components", []):
            name = Path(component["fmu"]).name
            component["fmu"] = str(fmu_dir.resolve() / name) if fmu_dir is not None else f"{FMU_FOLDER}/{name}"
        texts[dest / path.name] = json.dumps(doc, indent=2) + "\n"
    for path in sorted((src / CAMPAIGNS).glob("*.json")):
        texts[dest / CAMPAIGNS / path.name] = path.read_text()
    for path, text in texts.items():
        key = path.relative_to(dest).as_posix()
        if not force and _changed_by_user(path, record.get(key), text):
            out.kept.append(path)
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        record[key] = _digest(text)
        out.files.append(path)
    (dest / RECORD).write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    return out


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _changed_by_user(path: Path, written: str | None, text: str) -> bool:
    """Whether ``path`` holds something other than ``text`` that this module did not write there
    last (a user's edit, or a file it never wrote): read once."""
    if not path.exists():
        return False
    try:
        now = path.read_text()
    except (OSError, UnicodeDecodeError):
        return True
    return now != text and _digest(now) != written


def _read_record(dest: Path) -> dict:
    try:
        record = json.loads((dest / RECORD).read_text())
        return record if isinstance(record, dict) else {}
    except (OSError, ValueError):
        return {}


def systems(out: Path) -> Path:
    """The folder to run the shipped files from: ``ssp/`` in a checkout; for an install, a copy
    written into ``out/systems`` (kept beside the results it produced) naming the FMUs of the
    user's cache, which every study command shares."""
    if build_fmus.in_checkout():
        return source()
    write(out / "systems", fmu_dir=build_fmus.default_dest(), force=True)
    return out / "systems"

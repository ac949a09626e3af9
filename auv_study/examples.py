"""The scenario and campaign files this project ships: ``ssp/`` in a checkout, the same files as
``auv_study/ssp`` in the wheel (pyproject.toml maps one onto the other).

``write(DIR)`` copies them into DIR (``python -m auv_study examples -o DIR``) with each component's
``fmu`` pointing at the folder the FMUs are built in (build_fmus.default_dest(): the checkout's
``fmus/``, or the user's cache for an install), so that ``python -m orchestrator run DIR/scenario3.json``
builds the FMUs there on first use and runs. Campaign files keep their relative ``system`` paths.
"""
from __future__ import annotations

import json
from importlib.resources import files
from pathlib import Path

import build_fmus

CAMPAIGNS = "campaigns"


def source() -> Path:
    """The folder of the shipped files."""
    if build_fmus.in_checkout():
        return build_fmus.HERE / "ssp"
    return Path(str(files("auv_study") / "ssp"))


def write(dest: Path, fmu_dir: Path | None = None) -> list[Path]:
    """The system files into ``dest``, the campaign files into ``dest/campaigns``; returns them."""
    dest, src = Path(dest), source()
    fmu_dir = (fmu_dir or build_fmus.default_dest()).resolve()
    written = []
    for path in sorted(src.glob("*.json")):
        doc = json.loads(path.read_text())
        doc.pop("$schema", None)  # relative to the checkout; the copy is checked by the orchestrator
        for component in doc.get("components", []):
            component["fmu"] = str(fmu_dir / Path(component["fmu"]).name)
        written.append(_write(dest / path.name, json.dumps(doc, indent=2) + "\n"))
    for path in sorted((src / CAMPAIGNS).glob("*.json")):
        written.append(_write(dest / CAMPAIGNS / path.name, path.read_text()))
    return written


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def systems(out: Path) -> Path:
    """The folder to run the shipped files from: ``ssp/`` in a checkout; for an install, a copy
    written into ``out/systems`` (kept beside the results it produced)."""
    if build_fmus.in_checkout():
        return source()
    write(out / "systems")
    return out / "systems"

"""FMU builders: projects that can build the FMUs a system file names, when they are missing.

The master knows no FMU of its own. A project that builds FMUs from source registers a builder
under the entry-point group ``orchestrator.fmu_builders`` (see pyproject.toml); a builder is an
object with

    names() -> iterable of FMU file stems it builds (e.g. "Plant" for Plant.fmu)
    builds_into(folder: Path) -> bool, optional: whether it may build there (default: anywhere)
    outdated(folder: Path, names) -> list of those missing or older than their sources
    build(folder: Path, names, quiet: bool) -> None
        with an optional keyword ``self_contained``: FMUs that carry their own runtime (the exports'
        ``--self-contained``)
    portable_parameters(name, parameters) -> dict, optional: the same parameters without String
        values, for tools that pass none to an FMU (the SSP export writes those)
    result_packages() -> iterable of distribution names, optional: what its FMUs' results depend
        on (orchestrator/provenance.py: the log records their versions, a campaign's workers must
        have the client's)

``run`` asks the builders for every ``.fmu`` of the system whose stem one of them knows.
"""
from __future__ import annotations

from functools import lru_cache
from importlib.metadata import entry_points
from pathlib import Path

GROUP = "orchestrator.fmu_builders"


class BuildFailed(RuntimeError):
    """A builder could not build the FMUs a system needs; the message says which, where and why."""


@lru_cache(maxsize=1)
def builders() -> tuple:
    found = []
    for ep in entry_points(group=GROUP):
        try:
            found.append(ep.load())
        except Exception:  # a broken plug-in must not stop runs of FMUs it does not build
            continue
    return tuple(found)


def builder_for(fmu: Path):
    """The builder that knows ``fmu``'s stem and may build into its folder, or None."""
    if fmu.suffix != ".fmu":
        return None
    return next((b for b in builders() if fmu.stem in tuple(b.names())
                 and getattr(b, "builds_into", lambda folder: True)(fmu.parent)), None)


def _command(b) -> str:
    """How a user calls builder ``b`` (its ``command()``, if it says)."""
    return getattr(b, "command", lambda: f"python -m {getattr(b, '__name__', 'the builder')}")()


def build_hint(fmu: Path) -> str:
    """What to do about a missing FMU."""
    b = builder_for(fmu)
    if b is not None:
        return f"build it with `{_command(b)} --dest {fmu.parent}` (or let `orchestrator run` build it)"
    known = [b for b in builders() if fmu.suffix == ".fmu" and fmu.stem in tuple(b.names())]
    if known:
        return (f"{fmu.name} is built by `{_command(known[0])}` into its project's FMU folder, not into "
                f"{fmu.parent}; {PATH_HINT}")
    return PATH_HINT


# the FMU's path as given in the system file, which may have been absolute
PATH_HINT = "check the path (a relative one is read from the system file's folder)"


def portable_parameters(fmu: Path, parameters: dict, variables: set[str]) -> dict:
    """``parameters`` as the FMU's builder rewrites them for tools that pass no String, if it
    does and every name it gives is one of the FMU's ``variables``; else unchanged."""
    for b in builders():
        if fmu.suffix == ".fmu" and fmu.stem in tuple(b.names()) and hasattr(b, "portable_parameters"):
            try:
                out = b.portable_parameters(fmu.stem, parameters)
            except Exception:  # a value the rewrite cannot read: the FMU's own check will say why
                return dict(parameters)
            return out if set(out) <= variables else dict(parameters)
    return dict(parameters)


def ensure_fmus(fmus: list[Path], announce=None) -> None:
    """Build the FMUs in ``fmus`` that a builder knows and that are missing or out of date."""
    todo: dict[tuple[int, Path], list[str]] = {}
    by_id = {}
    for fmu in fmus:
        b = builder_for(fmu)
        if b is not None:
            by_id[id(b)] = b
            todo.setdefault((id(b), fmu.parent), []).append(fmu.stem)
    for (key, folder), names in todo.items():
        b = by_id[key]
        names = list(dict.fromkeys(names))
        try:
            stale = b.outdated(folder, names)
            if stale:
                if announce is not None:
                    announce(f"building {', '.join(stale)} into {folder}")
                b.build(folder, stale, quiet=True)
        except (OSError, SystemExit) as err:  # a folder that cannot be written, a builder's refusal
            raise BuildFailed(f"{', '.join(names)} cannot be built into {folder}: "
                              f"{getattr(err, 'strerror', None) or err}") from None


def self_contained_copies(fmus, folder: Path) -> dict[Path, Path]:
    """Each of ``fmus`` built anew into ``folder`` by its builder with ``self_contained=True``:
    {original: copy}. ValueError naming the first FMU that no builder can make so."""
    import inspect
    copies = {}
    for fmu in dict.fromkeys(Path(f) for f in fmus):
        b = next((b for b in builders() if fmu.suffix == ".fmu" and fmu.stem in tuple(b.names())), None)
        if b is None or "self_contained" not in inspect.signature(b.build).parameters:
            raise ValueError(f"{fmu}: no FMU builder of this installation makes it self-contained (only FMUs a "
                             f"registered builder knows can be); export without --self-contained")
        target = folder / fmu.stem
        target.mkdir(parents=True, exist_ok=True)
        b.build(target, [fmu.stem], quiet=True, self_contained=True, force=True)
        copies[fmu] = target / fmu.name
    return copies

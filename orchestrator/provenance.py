"""Which packages a run's results depend on, and their versions: for the log's metadata, the
campaign's record and its workers' check, and ``--version``. The master names only its own
dependencies; the rest comes from elsewhere:

- the distribution the master was installed with, from package metadata (``distribution()``);
- the packages the FMUs' results depend on, from the FMU builders (``result_packages()`` of each
  builder registered under ``orchestrator.fmu_builders``; build_fmus.py declares numpy, scipy,
  piqp, pythonfmu for this project's FMUs).
"""
from __future__ import annotations

import functools
import platform

MASTER = ("fmpy", "mcap", "numpy")                      # what the master itself runs on
CAMPAIGNS = ("dask", "distributed", "pandas", "pyarrow")  # what a campaign runs on (recorded)


@functools.lru_cache(maxsize=1)
def distribution() -> str:
    """The installed distribution this package came with (what ``pip install NAME[extra]`` takes)."""
    from importlib.metadata import packages_distributions
    names = packages_distributions().get(__name__.split(".")[0], [])
    return names[0] if names else __name__.split(".")[0]


@functools.lru_cache(maxsize=1)
def result_packages() -> tuple[str, ...]:
    """The distribution, fmpy, and every package a registered builder says its FMUs' results
    depend on, in that order, once each."""
    from .builders import builders
    named = [distribution(), "fmpy"]
    for b in builders():
        try:
            named += list(getattr(b, "result_packages", lambda: ())())
        except Exception:  # a broken plug-in must not stop runs
            continue
    return tuple(dict.fromkeys(named))


@functools.lru_cache(maxsize=4)  # importlib.metadata reads each package's files: 6 ms a package
def versions(packages: tuple[str, ...]) -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version
    out = {"python": platform.python_version()}
    for pkg in packages:
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def tool_versions() -> dict[str, str]:
    """What an MCAP log records: Python, the master's packages and the results' packages."""
    return versions(tuple(dict.fromkeys(result_packages() + MASTER)))


def recorded_versions() -> dict[str, str]:
    """What campaign.json records: the above and the campaign's own packages."""
    return versions(tuple(dict.fromkeys(result_packages() + MASTER + CAMPAIGNS)))


def worker_versions() -> dict[str, str]:
    """What a case's results depend on, in this process: compared with the client's at the start
    of a campaign (Python to its minor version)."""
    v = dict(versions(result_packages()))
    v["python"] = ".".join(v["python"].split(".")[:2])
    return v

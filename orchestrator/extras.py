"""Optional dependencies: what a command needs beyond running FMUs and single systems, and the
one message that says how to get it.

Running systems and FMUs needs the core install; the campaigns' engine (Dask), Parquet tables
(pyarrow) and the variance-based sensitivity (SALib) come with extras of the installed
distribution (pyproject.toml: ``[campaigns]``, ``[parquet]``); other packages name theirs the
same way (the study's optimiser: ``[study]``).
"""
from __future__ import annotations

import importlib.util
from functools import lru_cache


class MissingExtra(ImportError):
    """A command needs a package the install lacks; the message names the extra that has it."""


@lru_cache(maxsize=1)
def distribution() -> str:
    """The installed distribution this package came with (what ``pip install NAME[extra]`` takes)."""
    from importlib.metadata import packages_distributions
    names = packages_distributions().get(__name__.split(".")[0], [])
    return names[0] if names else __name__.split(".")[0]


def require(what: str, extra: str, *modules: str) -> None:
    """Raise ``MissingExtra`` unless every one of ``modules`` can be imported."""
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise MissingExtra(f"{what} needs {', '.join(missing)}, which this install lacks: "
                           f"pip install \"{distribution()}[{extra}]\"")


def campaigns(what: str = "campaigns") -> None:
    require(what, "campaigns", "dask", "distributed", "pyarrow", "SALib")


def parquet(what: str = "a Parquet table") -> None:
    require(what, "parquet", "pyarrow")

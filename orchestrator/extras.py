"""Optional dependencies: what a command needs beyond running FMUs and single systems, and the
one message that says how to get it.

Running systems and FMUs needs the core install; the campaigns' engine (Dask), Parquet tables
(pyarrow) and the variance-based sensitivity (SALib) come with extras of the installed
distribution (pyproject.toml: ``[campaigns]``, ``[parquet]``); other packages name theirs the
same way (the study's optimiser: ``[study]``).
"""
from __future__ import annotations

import importlib.util


class MissingExtra(ImportError):
    """A command needs a package the install lacks; the message names the extra that has it."""


def require(what: str, extra: str, *modules: str) -> None:
    """Raise ``MissingExtra`` unless every one of ``modules`` can be imported."""
    from .provenance import distribution
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise MissingExtra(f"{what} needs {', '.join(missing)}, which this install lacks: "
                           f"pip install \"{distribution()}[{extra}]\"")


def campaigns(what: str = "campaigns") -> None:
    require(what, "campaigns", "dask", "distributed", "pyarrow", "SALib")


def parquet(what: str = "a Parquet table") -> None:
    require(what, "parquet", "pyarrow")

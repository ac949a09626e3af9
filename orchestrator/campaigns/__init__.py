"""Campaigns: parameter sweeps, designs of experiments and Monte Carlo studies of one system, run
on Dask (docs/campaigns.md).

    from orchestrator import campaigns
    campaign = campaigns.load("ssp/campaigns/speed-envelope.json")   # every case checked
    summary = campaigns.run(campaign, "runs/speed-envelope", workers=2)
    rows = campaigns.read_rows(Path("runs/speed-envelope"))           # a pandas DataFrame

- ``spec``         the campaign file, its schema, the cases, every case checked
- ``design``       factors and designs (grid, lhs, sobol, random), seeded
- ``expressions``  the safe evaluator of ``set`` expressions
- ``metrics``      the metrics of one case, from its in-memory recording
- ``runner``       the Dask client: the cluster, the workers' check, the cases submitted, resume, faults
- ``worker``       one case in a worker: the system made once per process, the run, its row
- ``store``        the campaign's folder: its record, the Parquet rows, the logs, the lock
- ``report``       ``status`` and ``report.md``
"""
# Dask, pyarrow and SALib are the [campaigns] extra: the modules import without them (the core
# uses design's limits and the metrics), and each entry point below names the extra if missing.
from ..extras import campaigns as _require
from .report import report as _report, status as _status
from .runner import run as _run
from .store import CampaignError, read_rows as _read_rows

_SPEC = ("load", "Campaign", "Case")  # imported when first asked for: a worker, which runs cases
# (worker.run_case) and reads no campaign file, is spared the schema checker's import (jsonschema)


def run(campaign, out_dir, **options) -> dict:
    _require("campaigns.run")
    return _run(campaign, out_dir, **options)


def read_rows(out_dir):
    _require("campaigns.read_rows")
    return _read_rows(out_dir)


def report(out_dir):
    _require("campaign report")
    return _report(out_dir)


def status(out_dir) -> str:
    _require("campaign status")
    return _status(out_dir)


run.__doc__, read_rows.__doc__, report.__doc__, status.__doc__ = (_run.__doc__, _read_rows.__doc__,
                                                                  _report.__doc__, _status.__doc__)


def __getattr__(name: str):
    if name in _SPEC:
        _require("orchestrator.campaigns")
        from . import spec
        return getattr(spec, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["load", "run", "status", "report", "read_rows", "Campaign", "Case", "CampaignError"]

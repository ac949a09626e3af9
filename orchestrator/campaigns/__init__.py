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
- ``runner``       the Dask client and the worker task, Parquet rows, resume, faults
- ``report``       ``status`` and ``report.md``
"""
from .report import report, status
from .runner import CampaignError, read_rows, run

_SPEC = ("load", "Campaign", "Case")  # imported when first asked for: a worker, which runs cases
# (runner.run_case) and reads no campaign file, is spared the schema checker's import (jsonschema)


def __getattr__(name: str):
    if name in _SPEC:
        from . import spec
        return getattr(spec, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["load", "run", "status", "report", "read_rows", "Campaign", "Case", "CampaignError"]

"""``python -m auv_study robustness``: the study beyond the paper, regenerated in one command.

It runs (or resumes) the shipped campaigns, the speed envelope and the model uncertainty, for every
controller, computes the bound of every envelope cell, and writes ``docs/robustness.md``'s results
part with its figures: heatmaps of settling / bound, failure maps, Monte Carlo histograms and
percentiles, the sensitivity ranking, the worst cases with the command that reruns each, and the
paper's claims restated over the whole envelope.

The parts, each importing only the ones before it: ``campaigns`` (which files run, and running
them), ``results`` (tables and numbers, no plotting), ``figures`` (drawn from the results), and the
page: ``envelope_page``, ``uncertainty_page``, ``page`` (which writes them in one order).
"""
from __future__ import annotations

import sys
from pathlib import Path

from .campaigns import BEST, CLAIMS, CONTROLLERS, DIVERGED_DEG, DOC, KINDS, RUNS, TARGETS, campaign_file, \
    envelope_bounds, envelope_grid, run
from .page import write
from .results import (authority, envelope_table, failed, monte_carlo_stats, nominal_case, nominal_system,
                      percentile, rows, smc_guarantee, stop_on_target_ratio)

__all__ = ["BEST", "CLAIMS", "CONTROLLERS", "DIVERGED_DEG", "DOC", "KINDS", "RUNS", "TARGETS", "authority",
           "campaign_file", "envelope_bounds", "envelope_grid", "envelope_table", "failed", "main_run",
           "monte_carlo_stats", "nominal_case", "nominal_system", "percentile", "rows", "run", "smc_guarantee",
           "stop_on_target_ratio", "write"]


def main_run(args) -> int:
    out = Path(args.output)
    if not args.report_only:
        try:
            run(out, workers=args.workers, scheduler=args.scheduler,
                controllers=tuple(args.controllers or CONTROLLERS), progress=sys.stderr.isatty())
        except Exception as err:
            print(f"failed: {type(err).__name__}: {err}", file=sys.stderr)
            return 1
    try:
        path = write(out, Path(args.doc))
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {path} and its figures")
    return 0

"""Which factors drive a metric: Sobol' indices of a saltelli design (SALib's estimators, with
bootstrap confidence intervals) and Spearman rank correlations for any design.

A metric that is not finite in some cases (a run that never settles, a case that did not finish)
cannot enter a variance decomposition as it is: those cases count at the largest finite value
observed, and the count is returned so that a report can say how many.
"""
from __future__ import annotations

import numpy as np

from .design import DesignError


def completed(values: np.ndarray) -> tuple[np.ndarray, int]:
    """The metric with non-finite values replaced by the largest finite one; how many were."""
    v = np.asarray(values, dtype=float).copy()
    bad = ~np.isfinite(v)
    if bad.all():
        raise ValueError("no case has a finite value")
    v[bad] = np.max(v[~bad])
    return v, int(bad.sum())


def sobol_indices(design: dict, factor_names: list[str], rows, metric: str) -> dict:
    """First-order and total Sobol' indices of ``metric`` for a saltelli design's rows (a pandas
    DataFrame with the 'index' column); {"S1", "S1_conf", "ST", "ST_conf"} per factor, "replaced"."""
    from SALib.analyze import sobol

    if design.get("type") != "saltelli":
        raise DesignError("Sobol' indices need a saltelli design ($.design.type)")
    d = len(factor_names)
    second = bool(design.get("second_order", False))
    expected = design["samples"] * (2 * d + 2 if second else d + 2)
    ordered = rows.sort_values("index")
    index = ordered["index"].to_numpy()
    # a crossed design's rows of one value: every point's case of that value, evenly spaced
    in_order = len(index) == expected and (len(np.unique(np.diff(index))) <= 1 if design.get("cross")
                                           else bool((index == np.arange(expected)).all()))
    if not in_order:
        raise ValueError(f"a saltelli design of {design['samples']} base points needs all {expected} cases in "
                         f"order; the results hold {len(ordered)} (run the campaign to completion, --resume)")
    y, replaced = completed(ordered[metric].to_numpy(dtype=float))
    if np.ptp(y) == 0.0:
        zero = {f: {"S1": 0.0, "S1_conf": 0.0, "ST": 0.0, "ST_conf": 0.0} for f in factor_names}
        return {"indices": zero, "replaced": replaced}
    problem = {"num_vars": d, "names": list(factor_names), "bounds": [[0.0, 1.0]] * d}
    result = sobol.analyze(problem, y, calc_second_order=second, seed=int(design.get("seed", 0)))
    indices = {f: {"S1": float(result["S1"][k]), "S1_conf": float(result["S1_conf"][k]),
                   "ST": float(result["ST"][k]), "ST_conf": float(result["ST_conf"][k])}
               for k, f in enumerate(factor_names)}
    return {"indices": indices, "replaced": replaced}


def rank_correlations(rows, factor_names: list[str], metric: str) -> dict:
    """Spearman's rho of the metric with each numeric factor (non-finite values at the largest)."""
    from scipy.stats import spearmanr

    y, _ = completed(rows[metric].to_numpy(dtype=float))
    out = {}
    for f in factor_names:
        x = rows[f].to_numpy(dtype=float)
        out[f] = float(spearmanr(x, y).statistic) if np.ptp(x) > 0 and np.ptp(y) > 0 else 0.0
    return out

"""Factors and designs: the cases of a campaign, reproducible from the file's seed alone.

A factor is discrete (``values``), a range (``low``/``high``, uniform) or a distribution
(``uniform`` on low..high, ``normal`` with mean/std, ``lognormal`` with mu/sigma of the log;
``low``/``high`` truncate the last two), or a choice of which FMU fills a component
(``components``: its levels are names, each giving an FMU and its parameters per component; a
discrete factor in every design). Designs:

- ``grid``: the full factorial of the discrete factors' values and of ``levels`` points of each
  other factor (a range: evenly spaced including both ends; a distribution: its quantiles at
  (k + 0.5) / levels);
- ``lhs``, ``sobol``: scipy.stats.qmc's Latin hypercube and scrambled Sobol' points in [0, 1)^d,
  mapped through each factor's inverse distribution (a discrete factor: an even share of [0, 1)
  per value);
- ``random``: Monte Carlo, numpy's generator from ``SeedSequence(seed)``;
- ``saltelli``: SALib's Saltelli extension of Sobol' points for variance-based sensitivity:
  ``samples`` = N base points give N (d + 2) cases (first and total order indices), N (2 d + 2)
  with ``"second_order": true``; N a power of 2. Every case is still uniform in the unit cube, so
  the rows are also a Monte Carlo sample of the factors' distributions.

``"cross": [names]`` in a sampled design runs every sample point at every value of these
discrete factors (the full factorial of their values), so that two laws or two settings meet the
same draws of the others: a paired comparison (common random numbers). The points are drawn over
the other factors alone, and each point's cases follow each other (index = point x levels + k), so
that the rows of one value are, in index order, a whole design of their own (saltelli included).

All cases are made in the client before any worker starts, in index order: the seed alone fixes
them, whatever the number of workers or the order in which cases finish.
"""
from __future__ import annotations

import itertools
import math

import numpy as np

DEFAULT_LEVELS = 5
DEFAULT_MAX_CASES = 100_000  # a campaign above this is a mistake more often than a plan


class DesignError(ValueError):
    pass


class Factor:
    def __init__(self, name: str, spec: dict):
        # "label" and "unit" only name the factor in reports (the values are the file's as given)
        self.name, self.spec = name, spec
        where = f"$.factors.{name}"
        kinds = [k for k in ("values", "distribution", "components") if k in spec]
        if len(kinds) > 1:
            raise DesignError(f"{where}: give one of 'values', 'distribution' or 'components', not {' and '.join(kinds)}")
        self.fills: dict = {}  # level -> {component: {"fmu": ..., "parameters": ...}}: which FMU fills it
        if "components" in spec:
            self.kind, self.fills = "values", spec["components"]
            extra = sorted(set(spec) - {"components"} - set(DISPLAY))
            if extra:
                raise DesignError(f"{where}: a factor with 'components' takes nothing else (found {', '.join(extra)})")
            self.values = list(self.fills)
            return
        if "values" in spec:
            self.kind = "values"
            extra = sorted(set(spec) - {"values"} - set(DISPLAY))
            if extra:
                raise DesignError(f"{where}: a factor with 'values' takes nothing else (found {', '.join(extra)})")
            self.values = list(spec["values"])
            for v in self.values:
                if isinstance(v, float) and not math.isfinite(v):
                    raise DesignError(f"{where}.values: {v!r}: valid are finite numbers")
            return
        self.kind = spec.get("distribution", "range")
        low, high = spec.get("low", -math.inf), spec.get("high", math.inf)
        if self.kind in ("range", "uniform"):
            if "low" not in spec or "high" not in spec:
                raise DesignError(f"{where}: a range needs 'low' and 'high' (or 'values', or a 'distribution')")
            self.kind = "uniform"
        elif self.kind == "normal" and ("mean" not in spec or "std" not in spec):
            raise DesignError(f"{where}: a normal distribution needs 'mean' and 'std'")
        elif self.kind == "lognormal" and ("mu" not in spec or "sigma" not in spec):
            raise DesignError(f"{where}: a lognormal distribution needs 'mu' and 'sigma' (of the logarithm)")
        if self.kind == "lognormal" and "low" in spec and low <= 0:
            raise DesignError(f"{where}.low: {low}: a lognormal factor is > 0")
        if not low < high:
            raise DesignError(f"{where}: 'low' ({low}) must be below 'high' ({high})")
        self.low, self.high = low, high
        self.dist = self._distribution()
        # The truncation as a slice of the unit interval.
        self.u_low = float(self.dist.cdf(low)) if math.isfinite(low) else 0.0
        self.u_high = float(self.dist.cdf(high)) if math.isfinite(high) else 1.0
        if not self.u_high > self.u_low:
            raise DesignError(f"{where}: the distribution has no mass between {low} and {high}")

    def _distribution(self):
        from scipy import stats
        s = self.spec
        if self.kind == "uniform":
            return stats.uniform(loc=self.low, scale=self.high - self.low)
        if self.kind == "normal":
            return stats.norm(loc=s["mean"], scale=s["std"])
        return stats.lognorm(s=s["sigma"], scale=math.exp(s["mu"]))

    def levels(self, default: int) -> list:
        if self.kind == "values":
            return self.values
        n = int(self.spec.get("levels", default))
        if self.kind == "uniform":
            return [float(x) for x in np.linspace(self.low, self.high, n)] if n > 1 else [0.5 * (self.low + self.high)]
        return self.from_unit(((np.arange(n) + 0.5) / n))

    def from_unit(self, u) -> list:
        """Values for points u in [0, 1): the inverse distribution (truncated), or an even share per value."""
        u = np.asarray(u, dtype=float)
        if self.kind == "values":
            idx = np.minimum((u * len(self.values)).astype(int), len(self.values) - 1)
            return [self.values[i] for i in idx]
        x = self.dist.ppf(self.u_low + u * (self.u_high - self.u_low))
        return [float(v) for v in np.clip(x, self.low, self.high)]


DISPLAY = ("label", "unit")  # what a factor may carry besides its values, for reports


def factors(spec: dict) -> list[Factor]:
    return [Factor(name, f) for name, f in spec.items()]


def crossed(factor_list: list[Factor], design: dict) -> tuple[list[Factor], list[Factor]]:
    """(the factors the design crosses with every point, the others)."""
    names = list(design.get("cross", ()))
    known = {f.name: f for f in factor_list}
    for name in names:
        if name not in known:
            raise DesignError(f"$.design.cross: {name!r} is not a factor (factors: {', '.join(known)})")
        if known[name].kind != "values":
            raise DesignError(f"$.design.cross: {name!r} is not discrete: only factors with 'values' or "
                              f"'components' are crossed")
    if names and design["type"] == "grid":
        raise DesignError("$.design.cross: a grid crosses every factor already; cross is for sampled designs")
    if len(names) == len(factor_list) and names:
        raise DesignError("$.design.cross: every factor is crossed; use a grid")
    return [known[n] for n in names], [f for f in factor_list if f.name not in names]


def count(factor_list: list[Factor], design: dict) -> int:
    """How many cases the design makes, before making any."""
    kind = design["type"]
    cross, others = crossed(factor_list, design)
    if cross:
        return count(others, {k: v for k, v in design.items() if k != "cross"}) * math.prod(len(f.values) for f in cross)
    if kind == "grid":
        levels = design.get("levels", DEFAULT_LEVELS)
        return math.prod(len(f.values) if f.kind == "values" else int(f.spec.get("levels", levels))
                         for f in factor_list)
    n = int(design.get("samples") or 0)
    if kind == "saltelli":
        d = len(factor_list)
        return n * (2 * d + 2 if design.get("second_order", False) else d + 2)
    return n


def cases(factor_list: list[Factor], design: dict, max_cases: int = DEFAULT_MAX_CASES) -> list[dict]:
    """The factor values of every case, in index order; refused above ``max_cases``."""
    kind = design["type"]
    seed = design.get("seed")
    d = len(factor_list)
    total = count(factor_list, design)
    if total > max_cases:
        raise DesignError(f"$.design: the design makes {total} cases; at most {max_cases} "
                          f"(raise the cap with --max-cases)")
    cross, others = crossed(factor_list, design)
    if cross:  # the points over the others, each at every combination of the crossed values
        points = cases(others, {k: v for k, v in design.items() if k != "cross"}, max_cases)
        names = [f.name for f in factor_list]
        out = []
        for point in points:
            for combo in itertools.product(*(f.values for f in cross)):
                values = {**point, **dict(zip((f.name for f in cross), combo))}
                out.append({n: values[n] for n in names})
        return out
    if kind == "grid":
        if "samples" in design:
            raise DesignError("$.design.samples: a grid's size is the product of its levels; use 'levels'")
        grid = [f.levels(design.get("levels", DEFAULT_LEVELS)) for f in factor_list]
        return [dict(zip((f.name for f in factor_list), combo)) for combo in itertools.product(*grid)]
    n = design.get("samples")
    if n is None:
        raise DesignError(f"$.design.samples: a {kind} design needs the number of cases")
    if seed is None:
        raise DesignError(f"$.design.seed: a {kind} design needs a seed (any integer), so that its cases can be made again")
    from scipy.stats import qmc
    if kind == "lhs":
        unit = qmc.LatinHypercube(d=d, seed=np.random.default_rng(np.random.SeedSequence(seed))).random(n)
    elif kind == "saltelli":
        unit = saltelli_unit_points(d, n, design.get("second_order", False), seed)
        n = len(unit)
    elif kind == "sobol":
        unit = qmc.Sobol(d=d, scramble=True, seed=np.random.default_rng(np.random.SeedSequence(seed))).random(n)
    else:
        unit = np.random.default_rng(np.random.SeedSequence(seed)).random((n, d))
    columns = [f.from_unit(unit[:, j]) for j, f in enumerate(factor_list)]
    return [{f.name: columns[j][i] for j, f in enumerate(factor_list)} for i in range(n)]


def saltelli_unit_points(d: int, base: int, second_order: bool, seed: int) -> np.ndarray:
    """SALib's Saltelli sample of [0, 1)^d (rows in the order its estimators expect)."""
    from SALib.sample import sobol as saltelli
    if base < 2 or base & (base - 1):
        raise DesignError(f"$.design.samples: {base}: a saltelli design needs a power of 2 (e.g. 64, 128, 256)")
    problem = {"num_vars": d, "names": [f"x{j}" for j in range(d)], "bounds": [[0.0, 1.0]] * d}
    unit = saltelli.sample(problem, base, calc_second_order=second_order, scramble=True, seed=seed)
    return np.clip(unit, 0.0, np.nextafter(1.0, 0.0))  # from_unit maps [0, 1)

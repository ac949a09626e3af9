"""How the page writes numbers: a time or never, a value or a dash."""
from __future__ import annotations

import math


def _s(x) -> str:
    """A time in seconds, or never."""
    return _f(x) + ("" if _f(x) in ("never", "–") else " s")


def _f(x, pattern="{:.2f}") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "never" if isinstance(x, float) and x > 0 else "–"
    return pattern.format(x)

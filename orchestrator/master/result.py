"""The outcome of one run: how it ended, and the recorded signals as float64 arrays."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

EXIT_OK, EXIT_FAILED, EXIT_INVALID, EXIT_INTERRUPTED = 0, 1, 2, 130


@dataclass
class Result:
    """``completed`` or not, with the ``reason`` and the CLI's ``exit_code`` (0 done, 1 a fault,
    130 SIGINT); ``time`` and ``signals`` (``result["plant.psi"]``) hold what was recorded, with
    ``units`` and ``causality`` per signal; ``log`` holds every log message as
    (t, component, FMI status, text); ``output`` is the MCAP file, if one was written; ``parameters`` every parameter's value
    after initialization (recorded runs)."""
    completed: bool
    steps: int
    end_time: float
    reason: str = ""
    exit_code: int = EXIT_OK
    wall_time: float = 0.0
    simulated: float = 0.0
    messages: int = 0
    output: Path | None = None
    time: np.ndarray = field(default_factory=lambda: np.empty(0))
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    units: dict[str, str | None] = field(default_factory=dict)
    causality: dict[str, str] = field(default_factory=dict)
    log: list[tuple[float, str, int, str]] = field(default_factory=list)
    parameters: dict[str, object] = field(default_factory=dict)  # "component.name" after initialization
    timings: dict[str, float] = field(default_factory=dict)  # wall s of "setup", "loop", "finish"
    # a paced run (simulate(realtime=...)): the factor asked, the one achieved over the run, the
    # slowest sliding window's, whether it kept up (master/pacing.py)
    realtime: dict[str, object] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"{name!r} was not recorded; recorded: {', '.join(self.signals) or 'nothing'}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.signals

    def fail(self, reason: str, exit_code: int = EXIT_FAILED) -> None:
        if self.completed or not self.reason:
            self.reason = reason
        self.completed = False
        self.exit_code = self.exit_code or exit_code

    @property
    def real_time_factor(self) -> float:
        return self.simulated / self.wall_time if self.wall_time > 0 else float("inf")

    def to_structured(self) -> np.ndarray:
        """A numpy structured array: a ``time`` field and one field per signal."""
        dtype = [("time", "f8")] + [(name, "f8") for name in self.signals]
        out = np.empty(len(self.time), dtype=dtype)
        out["time"] = self.time
        for name, values in self.signals.items():
            out[name] = values
        return out

    def to_pandas(self):
        """A pandas DataFrame indexed by time (s), one column per signal."""
        import pandas as pd
        return pd.DataFrame(self.signals, index=pd.Index(self.time, name="time"))

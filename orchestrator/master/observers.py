"""Who watches a run (libcosim's observers). An observer sees an ``Observable`` -- names, units,
causality and the value arrays it may read -- never the execution itself:

    started(run)        after instantiation: what there is to see
    initialized(run)    after initialization: parameters can be read (``run.parameters(name)``)
    stepped(k, t)       after step k (k = 0: the initial values at the start time)
    logged(component, status, message, t)   an FMU's or the master's log message
    finished(result)    at the end, after a fault too; may mark the result failed
    publishes_to(log)   before the run, if it writes MCAP or streams live: channels of its own

``signals()`` says what an observer reads, so that nobody reads what nobody wants: None for every
variable, else a set of ``component.variable`` names (empty: none). The MCAP log
(records/mcap_logger.py), the in-memory ``Recorder`` and the ``Progress`` bar are observers.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..systems.model import System
from .slave import VALUE_TYPES, Slave, ValueBlocks, Variable


class ComponentView:
    """What an observer may see of one component."""

    def __init__(self, slave: Slave, blocks: ValueBlocks):
        self.name = slave.name
        self.fmu_path: Path = slave.fmu_path
        self.model_description = slave.md
        # The variables read every step, in the order of ``arrays``: Reals, Integers, Booleans.
        self.variables: list[Variable] = [v for t in VALUE_TYPES for v in slave.read_variables[t]]
        self.arrays = tuple(slave.values[t] for t in VALUE_TYPES)
        # where each array starts in the run's blocks (Observable.blocks): Reals in .reals, the
        # Integers and Booleans in .integers
        self.offsets = tuple(blocks.offsets[(slave.name, t)] for t in VALUE_TYPES)
        self._slave = slave

    def parameters(self, typed: bool = False) -> dict:
        """Every parameter's value as the FMU reports it (after initialization), as text; ``typed``:
        a number as a float, a Boolean as a bool, other text as it is."""
        return self._slave.parameter_values(typed)


@dataclass
class Observable:
    system: System
    algorithm: str
    order: list[str]
    steps: int
    components: dict[str, ComponentView]
    blocks: ValueBlocks  # every component's arrays, contiguous: one copy takes a whole step


class Observer:
    def signals(self) -> set[str] | None:
        return set()

    def started(self, run: Observable) -> None:
        pass

    def initialized(self, run: Observable) -> None:
        pass

    def stepped(self, k: int, t: float) -> None:
        pass

    def logged(self, component: str, status: int, message: str, t: float) -> None:
        pass

    def finished(self, result) -> None:
        pass

    def publishes_to(self, log) -> None:
        """Called before the run when it writes an MCAP log or streams live: an observer with
        messages of its own (e.g. a vehicle's pose) adds channels, ``log.add_channel(topic,
        message_encoding, schema_name, schema_encoding, schema) -> index``, and then publishes
        on them, ``log.publish(index, t, data)``, into the file and the live stream alike."""


class Recorder(Observer):
    """Keeps signals in memory: every step's values in preallocated blocks.

    ``select``: None for every Real, Integer and Boolean input, output and local; else an
    iterable of ``component.variable`` names (``component.*``: all of one component's).
    ``every``: keep every k-th step (k = 0, every, 2 every, ...) and the last one.

    Each step takes the kept values from the run's value blocks (Observable.blocks): a whole block
    in one row copy, a part of it with one ``np.take``; Reals as float64, Integers and Booleans as
    int32, both given as float64 signals at the end.
    """

    def __init__(self, select=None, every: int = 1):
        self.select = None if select is None else list(dict.fromkeys(select))
        self.every = every
        self._last = 0
        self.names: list[str] = []
        self.units: dict[str, str | None] = {}
        self.causality: dict[str, str] = {}
        self._columns: list[tuple[int, int]] = []  # per name: (block 0 Reals / 1 integers, column)
        self._blocks = [np.empty((0, 0)), np.empty((0, 0), dtype=np.int32)]
        self._copies: list = []  # (kept rows, the run's block as numpy, its columns or None: all)
        self._time = np.empty(0)
        self._count = 0
        self._order = None  # the caller's order of the names, once started
        self.parameters: dict[str, object] = {}

    def signals(self) -> set[str] | None:
        if self.select is None or any(n.endswith(".*") for n in self.select):
            return None
        return set(self.select)

    def started(self, run: Observable) -> None:
        wanted = None if self.select is None else set(self.select)
        whole = {n[:-2] for n in wanted if n.endswith(".*")} if wanted is not None else set()
        if wanted is not None:
            known = {f"{c}.{v.name}" for c, view in run.components.items() for v in view.variables}
            missing = [n for n in self.select if n not in known and not (n.endswith(".*") and n[:-2] in run.components)]
            if missing:
                raise KeyError(f"cannot record {', '.join(missing)}: not an input, output or local "
                               f"Real, Integer or Boolean variable of the system")
        chosen: list[list[int]] = [[], []]  # per block (Reals, integers): the columns kept, in name order
        for name, view in run.components.items():
            offset = 0
            for kind, array, start in zip((0, 1, 1), view.arrays, view.offsets):
                vs = view.variables[offset:offset + len(array)]
                offset += len(array)
                for i, v in enumerate(vs):
                    full = f"{name}.{v.name}"
                    if wanted is None or name in whole or full in wanted:
                        self.names.append(full)
                        self.units[full] = v.unit
                        self.causality[full] = v.causality
                        self._columns.append((kind, len(chosen[kind])))
                        chosen[kind].append(start + i)
        if self.select is not None and not whole:  # the caller's order
            order = {n: i for i, n in enumerate(self.names)}
            self._order = [order[n] for n in self.select]
        else:
            self._order = None
        self._last = run.steps
        kept = run.steps // self.every + 2  # k = 0, every, ... and the last
        # A block of which half or more is kept is stored whole (one row copy a step); of a smaller
        # part only the kept columns (one np.take), so memory stays within twice what is kept.
        sources = run.blocks.numpy()
        full = [2 * len(cols) >= len(src) for src, cols in zip(sources, chosen)]
        self._columns = [(kind, chosen[kind][at] if full[kind] else at) for kind, at in self._columns]
        self._blocks = [np.empty((kept, len(src) if f else len(cols)), dtype=src.dtype)
                        for src, cols, f in zip(sources, chosen, full)]
        self._copies = [(block, src, None if f else np.asarray(cols))
                        for block, src, cols, f in zip(self._blocks, sources, chosen, full) if cols]
        self._time = np.empty(kept)

    def initialized(self, run: Observable) -> None:
        self.parameters = {f"{name}.{k}": v for name, view in run.components.items()
                           for k, v in view.parameters(typed=True).items()}

    def stepped(self, k: int, t: float) -> None:
        if k % self.every and k != self._last:
            return
        i = self._count
        for block, source, columns in self._copies:
            if columns is None:
                block[i] = source
            else:
                np.take(source, columns, out=block[i], mode="clip")  # valid indices; no buffering
        self._time[i] = t
        self._count = i + 1

    def finished(self, result) -> None:
        n = self._count
        result.time = self._time[:n].copy()
        names = self.names if self._order is None else [self.names[i] for i in self._order]
        rows = range(len(self.names)) if self._order is None else self._order
        blocks = self._blocks
        result.signals = {name: blocks[self._columns[r][0]][:n, self._columns[r][1]].astype(np.float64)
                          for name, r in zip(names, rows)}
        result.units = {n: self.units[n] for n in names}
        result.causality = {n: self.causality[n] for n in names}
        result.parameters = self.parameters
        self._blocks = [np.empty((0, 0)), np.empty((0, 0), dtype=np.int32)]
        self._copies = []


class Progress(Observer):
    """A progress bar on a terminal (tqdm, stderr); nothing otherwise."""

    def __init__(self, enabled: bool | None = None):
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.bar = None
        self.every = 1

    def started(self, run: Observable) -> None:
        if self.enabled:
            from tqdm import tqdm
            self.bar = tqdm(total=run.steps, desc=run.system.name, unit="step", mininterval=0.2, leave=False)
            self.every = max(1, run.steps // 200)

    def stepped(self, k: int, t: float) -> None:
        if self.bar is not None and k % self.every == 0:
            self.bar.n = k
            self.bar.refresh()

    def finished(self, result) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

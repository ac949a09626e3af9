"""The stepping loop in C (stepper.c): one call from Python a step instead of one per FMI function.

A step of four FMUs is about twenty FMI calls; from Python each costs about 1 us of ctypes
argument conversion whatever the FMU does (docs/performance.md). ``NativeSteps`` hands the same
functions, components and ctypes arrays the Python loop uses (``ComponentStep``) to C, which
makes the same calls in the same order: the results are identical, bit for bit
(tests/master/test_stepper.py runs both).

The wheel carries the library compiled (setup.py); elsewhere it is compiled at first use with the
machine's C compiler into the user's cache
(``$XDG_CACHE_HOME/orchestrator`` or ``~/.cache/orchestrator``; a temporary folder where that is
not writable), named by the source's hash, so a changed source builds anew and concurrent
processes never see a half-written file. Without a compiler, or with ``ORCHESTRATOR_STEPPER=python``
in the environment, the Python loop runs.
"""
from __future__ import annotations

import ctypes
import os
import sys
import tempfile
from pathlib import Path

from .slave import FmiCallFailed
from .stepper_build import PREBUILT, SOURCE, compile_to, library_name, verified

MAX_READS = 3
ENVIRONMENT = "ORCHESTRATOR_STEPPER"  # "python": the Python loop; anything else: C where it builds

_library: list = []  # [CDLL or None], once per process


class Part(ctypes.Structure):
    """stepper.c's Part: one component's part of a step."""
    _fields_ = [("component", ctypes.c_void_p),
                ("set_real", ctypes.c_void_p),
                ("do_step", ctypes.c_void_p),
                ("n_inputs", ctypes.c_size_t),
                ("input_refs", ctypes.c_void_p),
                ("input_values", ctypes.c_void_p),
                ("sources", ctypes.c_void_p),
                ("n_reads", ctypes.c_size_t),
                ("get", ctypes.c_void_p * MAX_READS),
                ("read_refs", ctypes.c_void_p * MAX_READS),
                ("read_values", ctypes.c_void_p * MAX_READS),
                ("read_counts", ctypes.c_size_t * MAX_READS)]


class Step(ctypes.Structure):
    """stepper.c's Step: a step's arguments, and what failed."""
    _fields_ = [("parts", ctypes.c_void_p), ("n", ctypes.c_size_t), ("jacobi", ctypes.c_int),
                ("t", ctypes.c_double), ("h", ctypes.c_double),
                ("failed_part", ctypes.c_size_t), ("failed_call", ctypes.c_int)]


def cache_folder() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "orchestrator"


def library():
    """The compiled stepper.c, or None (no compiler, or the Python loop was asked for): the wheel's
    prebuilt one, else one compiled here at first use into the user's cache, used only when its
    bytes are those recorded at its compilation and it has the step function; a damaged one is
    compiled again, with one line."""
    if os.environ.get(ENVIRONMENT, "").strip().lower() == "python":
        return None
    if _library:
        return _library[0]
    name = library_name()
    lib = None
    for path in (PREBUILT / name, cache_folder() / name,
                 Path(tempfile.gettempdir()) / f"orchestrator-{os.getuid()}" / name):
        try:
            if path.parent == PREBUILT:
                if not path.is_file():
                    continue
            elif not (path.is_file() and (state := verified(path))):
                if path.is_file() and state is False:
                    print(f"orchestrator: the C stepper {path} is not the library compiled there (damaged or "
                          f"replaced): compiled again", file=sys.stderr)
                if not compile_to(path):
                    continue
            # PyDLL: the GIL stays held through the step. The FMUs here are Python and take it
            # anyway; a CDLL would drop it for the call and each FMU take it back, twice a step.
            candidate = ctypes.PyDLL(str(path))
            candidate.orchestrator_step.restype = ctypes.c_int  # no such symbol: AttributeError
            lib = candidate
            break
        except (OSError, AttributeError) as err:
            print(f"orchestrator: the C stepper {path} cannot be used ({err}): trying the next place", file=sys.stderr)
            continue
    if lib is None:
        print("orchestrator: no C stepper could be had (none prebuilt for this platform, and no C compiler or no "
              "writable cache folder here): the stepping loop runs in Python (about 1.6x slower)", file=sys.stderr)
    _library.append(lib)
    return lib


def is_c_function(f) -> bool:
    """A loaded C function (a ctypes function pointer), not a Python wrapper."""
    return isinstance(f, ctypes._CFuncPtr)


def _address(obj) -> int:
    return ctypes.cast(obj, ctypes.c_void_p).value or 0


class NativeSteps:
    """The C loop over ``sequence`` (ComponentSteps, in stepping order); ``step(t, h)`` as the
    Python algorithms' step. The input modifiers' fixed values are read through ``refresh``."""

    def __init__(self, lib, sequence: list, jacobi: bool):
        self.sequence = sequence
        self._fn = lib.orchestrator_step
        self._parts = (Part * len(sequence))()
        self._step = Step(parts=ctypes.addressof(self._parts), n=len(sequence), jacobi=1 if jacobi else 0)
        self._cells: list = []  # per part: its sources and the fixed values' cells (kept alive here)
        for part, c in zip(self._parts, sequence):
            part.component = c.component
            part.set_real, part.do_step = _address(c.set_real), _address(c.do_step)
            part.n_inputs = c.n_inputs
            part.input_refs = _address(c.input_refs) if c.n_inputs else None
            part.input_values = _address(c.input_values) if c.n_inputs else None
            sources = (ctypes.c_void_p * max(c.n_inputs, 1))()
            fixed = (ctypes.c_double * max(c.n_inputs, 1))()
            self._cells.append((sources, fixed))
            part.sources = _address(sources)
            if len(c.reads) > MAX_READS:
                raise ValueError("a component reads more than three value types")
            part.n_reads = len(c.reads)
            for r, read in enumerate(c.reads):
                part.get[r] = _address(read.function)
                part.read_refs[r] = _address(read.refs)
                part.read_values[r] = _address(read.values)
                part.read_counts[r] = read.count
        self.refresh()
        self._pointer = ctypes.byref(self._step)

    def refresh(self) -> None:
        """Point each input at its source: its connection's, or its fixed cell if an input
        modifier fixed it (ComponentStep.fixed), as ComponentStep.feed would."""
        for c, (sources, fixed) in zip(self.sequence, self._cells):
            size = ctypes.sizeof(ctypes.c_double)
            for src, i, j in c.copies:
                sources[j] = ctypes.addressof(src) + i * size
            for j, value in c.fixed:
                fixed[j] = value
                sources[j] = ctypes.addressof(fixed) + j * size

    def step(self, t: float, h: float) -> None:
        s = self._step
        s.t = t
        s.h = h
        status = self._fn(self._pointer)
        if status:
            c = self.sequence[s.failed_part]
            call = s.failed_call
            name = "fmi2SetReal" if call == 0 else "fmi2DoStep" if call == 1 else c.reads[call - 2].fmi_name
            raise FmiCallFailed(c.name, name, status, t)

"""How the components step: Gauss-Seidel or Jacobi over a fixed communication step.

Both move values along the connections with a plan made once: for each component a
``ComponentStep`` that holds everything its step touches, resolved before the loop (the loop
makes no lookups, builds nothing, checks every status):

- Gauss-Seidel: one component after another in an order derived from the connection graph; each
  sees the outputs its predecessors produced in this step.
- Jacobi: every component steps from the values of the previous step (libcosim's master).

Manipulators change inputs only through ``InputModifiers`` (libcosim's input modifiers): a
modified input takes its fixed value after the connection's copy, the copy lists never change.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from fmpy.fmi2 import fmi2Real

from ..status import Status
from ..systems.model import Endpoint, System
from . import stepper
from .slave import FmiCallFailed, Read, Slave

_WARNING = Status.WARNING


def stepping_order(system: System) -> list[str]:
    """Sources first, then along the connections; a cycle is entered at the component declared first.

    Within a feedback loop any order gives the loop one step of delay; entering it where the file
    declares first keeps the order predictable (and the file can give an explicit order).
    """
    if system.order:
        return list(system.order)
    names = [c.name for c in system.components]
    feeds = {n: set() for n in names}
    for conn in system.connections:
        if conn.start.component != conn.end.component:
            feeds[conn.end.component].add(conn.start.component)
    order: list[str] = []
    placed: set[str] = set()
    while len(order) < len(names):
        ready = [n for n in names if n not in placed and feeds[n] <= placed]
        nxt = ready[0] if ready else next(n for n in names if n not in placed)
        order.append(nxt)
        placed.add(nxt)
    return order


@dataclass(eq=False)
class ComponentStep:
    """One component's part of a step: its inputs' sources, its FMI functions, its reads."""
    name: str
    slave: Slave
    copies: list          # (source values, source index, input index): the connections
    fixed: list = field(default_factory=list)  # (input index, value): the input modifiers
    positions: dict = field(default_factory=dict)  # input name -> input index

    def __post_init__(self):
        s = self.slave
        self.component, self.set_real, self.do_step = s.component, s.set_real, s.do_step
        self.input_refs, self.input_values, self.n_inputs = s.input_refs, s.input_values, s.n_inputs
        self.reads: list[Read] = s.reads()

    def feed(self, t: float) -> None:
        values = self.input_values
        for src, i, j in self.copies:
            values[j] = src[i]
        for j, value in self.fixed:
            values[j] = value
        if self.n_inputs:
            status = self.set_real(self.component, self.input_refs, self.n_inputs, values)
            if status > _WARNING:
                raise FmiCallFailed(self.name, "fmi2SetReal", status, t)

    def advance(self, t: float, h: float) -> None:
        status = self.do_step(self.component, t, h, 1)
        if status > _WARNING:
            raise FmiCallFailed(self.name, "fmi2DoStep", status, t)

    def read(self, t: float) -> None:
        component = self.component
        for r in self.reads:
            status = r.function(component, r.refs, r.count, r.values)
            if status > _WARNING:
                raise FmiCallFailed(self.name, r.fmi_name, status, t)


def plan(system: System, slaves: dict[str, Slave], exposed: list[Endpoint]) -> dict[str, ComponentStep]:
    """The ComponentStep of every component: its connected inputs, plus the ``exposed`` inputs
    that manipulators may set (an unconnected one holds its start value until they do)."""
    sources: dict[tuple[str, str], tuple] = {}
    for conn in system.connections:
        src = slaves[conn.start.component]
        sources[(conn.end.component, conn.end.variable)] = (src.values["Real"], src.real_index[conn.start.variable])
    for ep in exposed:
        ep = Endpoint.parse(ep) if isinstance(ep, str) else ep
        key = (ep.component, ep.variable)
        if key not in sources:
            start = next(v for v in slaves[ep.component].md.modelVariables if v.name == ep.variable).start
            sources[key] = (constant(float(start or 0.0)), 0)
    inputs: dict[str, list[str]] = {n: [] for n in slaves}
    for (comp, var) in sources:
        inputs[comp].append(var)
    steps = {}
    for name, slave in slaves.items():
        slave.connect_inputs(inputs[name])
        copies = [(*sources[(name, var)], j) for j, var in enumerate(inputs[name])]
        steps[name] = ComponentStep(name, slave, copies, positions={v: j for j, v in enumerate(inputs[name])})
    return steps


def constant(value: float):
    """A one-element array: a constant source in a copy list."""
    arr = (fmi2Real * 1)()
    arr[0] = value
    return arr


class InputModifiers:
    """What manipulators may do to inputs: fix one at a value from now on, or release it.
    ``changed()`` is called after each change (the C loop re-points its inputs)."""

    def __init__(self, steps: dict[str, ComponentStep], changed=lambda: None):
        self._steps = steps
        self._changed = changed

    def set(self, target: Endpoint | str, value: float) -> None:
        """Fix the input ``target`` ("component.variable" or an Endpoint) at ``value`` from now on."""
        target = Endpoint.parse(target) if isinstance(target, str) else target
        step = self._steps[target.component]
        j = step.positions[target.variable]
        step.fixed[:] = [(k, v) for k, v in step.fixed if k != j] + [(j, float(value))]
        self._changed()

    def set_parameter(self, target: Endpoint | str, value: float, t: float) -> None:
        """Set the tunable parameter ``target`` before the step from ``t`` (FMI 2.0 allows it in
        step mode); the FMU's refusal is an FmiCallFailed, as any call's."""
        target = Endpoint.parse(target) if isinstance(target, str) else target
        self._steps[target.component].slave.set(target.variable, value, time=t)

    def release(self, target: Endpoint | str) -> None:
        target = Endpoint.parse(target) if isinstance(target, str) else target
        step = self._steps[target.component]
        j = step.positions[target.variable]
        step.fixed[:] = [(k, v) for k, v in step.fixed if k != j]
        self._changed()


class Algorithm:
    """Steps the components in ``order``. A class that declares ``c_loop`` (stepper.c's mode: 0
    Gauss-Seidel, 1 Jacobi) in its own body steps in C (stepper.py) where that is available and
    every FMI function is a loaded C function; else, and for any other algorithm (a subclass
    included), its Python ``step``."""
    name = ""

    def __init__(self, steps: dict[str, ComponentStep], order: list[str]):
        self.sequence = [steps[n] for n in order]
        self.native = None
        mode = type(self).__dict__.get("c_loop")
        lib = stepper.library() if mode is not None else None
        if lib is not None and all(stepper.is_c_function(f) for c in self.sequence
                                   for f in (c.set_real, c.do_step, *(r.function for r in c.reads))):
            self.native = stepper.NativeSteps(lib, self.sequence, jacobi=mode == 1)
            self.step = self.native.step

    def inputs_changed(self) -> None:
        """An input modifier fixed or released an input."""
        if self.native is not None:
            self.native.refresh()

    def propagate(self, t: float) -> None:
        """Initialization: inputs from the current outputs, in stepping order."""
        for c in self.sequence:
            c.feed(t)
            c.read(t)

    def step(self, t: float, h: float) -> None:
        raise NotImplementedError


class GaussSeidel(Algorithm):
    name = "gauss-seidel"
    c_loop = 0  # stepper.c makes the calls below, in this order

    def step(self, t: float, h: float) -> None:
        for c in self.sequence:
            c.feed(t)
            c.advance(t, h)
            c.read(t)


class Jacobi(Algorithm):
    name = "jacobi"
    c_loop = 1

    def step(self, t: float, h: float) -> None:
        sequence = self.sequence
        for c in sequence:
            c.feed(t)
        for c in sequence:
            c.advance(t, h)
        for c in sequence:
            c.read(t)


ALGORITHMS = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi}

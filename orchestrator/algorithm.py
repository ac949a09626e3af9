"""How the components step: Gauss-Seidel or Jacobi over a fixed communication step.

Both move values along the connections with a plan made once: for each component, a list of
(source values, source index, input index) copied into its input array before it steps.

- Gauss-Seidel: one component after another in an order derived from the connection graph; each
  sees the outputs its predecessors produced in this step.
- Jacobi: every component steps from the values of the previous step (libcosim's master).
"""
from __future__ import annotations

from fmpy.fmi2 import fmi2Real

from .slave import FmiCallFailed, Slave
from .system import System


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


class Plan:
    """The copy lists of every component: which value goes to which input."""

    def __init__(self, system: System, slaves: dict[str, Slave]):
        self.slaves = slaves
        self.transfers: dict[str, list] = {}
        self.positions: dict[tuple[str, str], int] = {}
        inputs: dict[str, list[str]] = {n: [] for n in slaves}
        sources: dict[tuple[str, str], tuple] = {}
        for conn in system.connections:
            src = slaves[conn.start.component]
            sources[(conn.end.component, conn.end.variable)] = (src.real_values, src.real_index[conn.start.variable])
        for ev in system.events:
            key = (ev.target.component, ev.target.variable)
            if key not in sources:  # not connected: hold its start value until the event
                start = next(v for v in slaves[key[0]].md.modelVariables if v.name == key[1]).start
                sources[key] = (constant(float(start or 0.0)), 0)
        for (comp, var) in sources:
            inputs[comp].append(var)
        for name, slave in slaves.items():
            slave.connect_inputs(inputs[name])
            self.transfers[name] = []
            for j, var in enumerate(inputs[name]):
                values, i = sources[(name, var)]
                self.transfers[name].append((values, i, j))
                self.positions[(name, var)] = j

    def hold(self, component: str, variable: str, value: float) -> None:
        """From now on, the input takes ``value`` instead of its source."""
        j = self.positions[(component, variable)]
        copies = self.transfers[component]  # changed in place: the algorithm holds this list
        copies[:] = [(v, i, k) for (v, i, k) in copies if k != j] + [(constant(value), 0, j)]


def constant(value: float):
    """A one-element array: a constant (an event's value) in a copy list."""
    arr = (fmi2Real * 1)()
    arr[0] = value
    return arr


class Algorithm:
    """Steps the components; ``calls`` holds, per component in order, everything its step
    touches (resolved once: the loop makes no lookups, builds nothing, checks every status)."""
    name = ""

    def __init__(self, plan: Plan, order: list[str]):
        self.plan = plan
        self.sequence = [(n, plan.slaves[n]) for n in order]
        self.calls = [(n, plan.transfers[n], *plan.slaves[n].hot_path()) for n in order]

    def propagate(self, t: float) -> None:
        """Initialization: inputs from the current outputs, in stepping order."""
        for name, copies, component, set_real, do_step, inputs, values, n, reads in self.calls:
            _feed(name, copies, component, set_real, inputs, values, n, t)
            _read(name, component, reads, t)

    def step(self, t: float, h: float) -> None:
        raise NotImplementedError


def _feed(name, copies, component, set_real, inputs, values, n, t):
    for src, i, j in copies:
        values[j] = src[i]
    if n:
        status = set_real(component, inputs, n, values)
        if status > 1:
            raise FmiCallFailed(name, "fmi2SetReal", status, t)


def _read(name, component, reads, t):
    for get, refs, n, values, fname in reads:
        status = get(component, refs, n, values)
        if status > 1:
            raise FmiCallFailed(name, fname, status, t)


class GaussSeidel(Algorithm):
    name = "gauss-seidel"

    def step(self, t: float, h: float) -> None:
        for name, copies, component, set_real, do_step, inputs, values, n, reads in self.calls:
            _feed(name, copies, component, set_real, inputs, values, n, t)
            status = do_step(component, t, h, 1)
            if status > 1:
                raise FmiCallFailed(name, "fmi2DoStep", status, t)
            _read(name, component, reads, t)


class Jacobi(Algorithm):
    name = "jacobi"

    def step(self, t: float, h: float) -> None:
        calls = self.calls
        for name, copies, component, set_real, do_step, inputs, values, n, reads in calls:
            _feed(name, copies, component, set_real, inputs, values, n, t)
        for name, copies, component, set_real, do_step, inputs, values, n, reads in calls:
            status = do_step(component, t, h, 1)
            if status > 1:
                raise FmiCallFailed(name, "fmi2DoStep", status, t)
        for name, copies, component, set_real, do_step, inputs, values, n, reads in calls:
            _read(name, component, reads, t)


ALGORITHMS = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi}

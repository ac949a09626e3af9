"""The study's heading-step metrics as campaign metric kinds (entry point ``auv``, see
pyproject.toml): ``{"name": "turn", "kind": "auv.heading_step", "after": 30, "before": 80}`` gives
the columns ``turn.settling_1deg_s``, ``turn.overshoot_pct``, ... (every field of
``auv_study.metrics.Metrics`` that is a number), or one column with ``"field": "settling_1deg_s"``.
``"hold"`` (s, default 5) is how long the heading must stay in its band after entering it for the
settling to count.
"""
from __future__ import annotations

from orchestrator.analysis import DEFAULT_HOLD_S
from orchestrator.campaigns.metrics import seconds

from .metrics import Metrics, result_metrics

NEEDED = ["plant.psi", "plant.r", "plant.delta", "plant.u_bow", "plant.b_rudder", "plant.b_bow", "plant.tau_act",
          "reference.psi_d", "reference.U_cmd", "allocator.delta_cmd", "allocator.u_bow_cmd", "allocator.tau_c",
          "allocator.residual"]
NUMBER_FIELDS = [f for f, t in Metrics.__annotations__.items() if t == "float"]


class HeadingStep:
    def signals(self, spec: dict) -> list[str]:
        return NEEDED

    def compute(self, result, spec: dict):
        window = (spec.get("after", float(result.time[0])), spec.get("before", float(result.time[-1])))
        m = result_metrics(result, window, seconds(spec.get("hold", DEFAULT_HOLD_S), "hold"))
        if "field" in spec:
            return getattr(m, spec["field"])
        return {f: float(getattr(m, f)) for f in NUMBER_FIELDS}


KINDS = {"heading_step": HeadingStep()}

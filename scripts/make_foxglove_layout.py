"""Write docs/foxglove-layout.json: the Foxglove layout of a heading-loop run, live or from its
MCAP log, built with foxglove-sdk's layout types (foxglove.layouts) so that it is valid by
construction:

    python scripts/make_foxglove_layout.py [-o docs/foxglove-layout.json] [--check]

Panels: the heading against the reference; the rudder and the bow thruster on axes that end at
their limits (30 deg = 0.5236 rad, +-1); the allocator's split (the moment asked, the moment the
actuators give, what the QP left); the 3D panel following the vehicle (its hull, its desired
heading as an arrow, its track: auv_study/live_view.py); the parameters panel to steer the gains.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "foxglove-layout.json"
RUDDER_LIMIT_RAD = math.radians(30.0)  # docs/physics-corrections.md: delta_max
BOW_LIMIT = 1.0                        # u_bow_max


def layout() -> str:
    import foxglove.layouts as fl

    def plot(title, series, y_label, y_range=None):
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=v, label=label, timestamp_method="receiveTime") for v, label in series],
            y_axis_label=y_label, show_legend=True, legend_display="top",
            min_y_value=None if y_range is None else y_range[0],
            max_y_value=None if y_range is None else y_range[1]))

    heading = plot("Heading against the reference", [("/plant.psi", "psi (rad)"),
                                                     ("/reference.psi_d", "psi_d (rad)")], "rad")
    rudder = plot("Rudder (axis = its ±30° limit)", [("/plant.delta", "delta (rad)"),
                                                     ("/allocator.delta_cmd", "delta_cmd (rad)")], "rad",
                  (-RUDDER_LIMIT_RAD, RUDDER_LIMIT_RAD))
    bow = plot("Bow thruster (axis = its ±1 limit)", [("/plant.u_bow", "u_bow"),
                                                      ("/allocator.u_bow_cmd", "u_bow_cmd")], "1",
               (-BOW_LIMIT, BOW_LIMIT))
    split = plot("Allocation: moment asked, given, left", [("/allocator.tau_c", "tau_c asked (N.m)"),
                                                          ("/plant.tau_act", "tau_act given (N.m)"),
                                                          ("/allocator.residual", "residual (N.m)")], "N.m")
    scene = fl.ThreeDeePanel(title="The vehicle: hull, desired heading (arrow), track", config=fl.ThreeDeeConfig(
        follow_tf="auv", fixed_frame="world", follow_mode="follow-position",
        topics={"/vehicle/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True),
                "/vehicle/path": fl.BaseRendererPosesTopicSettings(visible=True, type="line", line_width=0.1)}))
    steer = fl.ParametersPanel(title="Steer: tunable gains and Real inputs")
    content = fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(content=heading), fl.SplitItem(content=rudder), fl.SplitItem(content=bow),
            fl.SplitItem(content=split)])),
        fl.SplitItem(proportion=2, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(proportion=2, content=scene), fl.SplitItem(proportion=1, content=steer)])),
    ])
    return json.dumps(json.loads(fl.Layout(content=content).to_json()), indent=1) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-o", "--output", type=Path, default=OUT)
    p.add_argument("--check", action="store_true", help="exit 1 if the file differs from what would be written")
    args = p.parse_args(argv)
    text = layout()
    if args.check:
        same = args.output.is_file() and args.output.read_text() == text
        print(f"{args.output}: {'current' if same else 'out of date: run python scripts/make_foxglove_layout.py'}")
        return 0 if same else 1
    args.output.write_text(text)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

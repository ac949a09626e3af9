"""What the paper claims, as numbers: the one place the claim thresholds, the scenario windows and
the scenario-2 steps are written (``reproduce`` checks them on the runs, the tests assert them)."""
from __future__ import annotations

import math

from components.models.physics import VehicleModel, bang_bang_time

# Each scenario's metrics window (s): scenarios 1 and 2 the whole run, scenario 3 from the turn.
WINDOWS = {"scenario1": (0.0, 80.0), "scenario2": (0.0, 80.0), "scenario3": (30.0, 80.0)}
S2_STEPS = [(5.0, 20.0), (20.0, 35.0), (35.0, 50.0), (50.0, 65.0), (65.0, 80.0)]
S1_WINDOW_LOW_SPEED, S1_WINDOW_HIGH_SPEED = (10.0, 40.0), (50.0, 80.0)

# The claims with the tolerances docs/physics-corrections.md gives them (docs/results.md restates them).
S1_SETTLING_MAX_S = 5.5            # "settles within 1 deg in about 5 s"
S1_STEADY_MEAN_MAX_DEG = 0.1       # "no steady error"
NO_OVERSHOOT_MAX_PCT = 2.0         # "no overshoot"
S1_PID_RIPPLE_MIN_DEG = 3.0        # "PID oscillates about +-4 deg" (peak to peak)
BOW_SHARE_LOW_SPEED_MIN = 0.9      # "bow thruster dominant at 0.4 m/s"
BOW_SHARE_HIGH_SPEED_MAX = 0.1     # "near zero after the speed doubles"
S2_OVERSHOOT_MAX_PCT = 8.0         # within the disturbance ripple (about 5 % of a 10 deg step)
S2_RUDDER_SATURATED_MIN = 0.2      # "rudder-only SMC pins the rudder at its limit"
S3_SATURATION_WINDOW = (30.0, 33.0)
S3_SATURATED_RUDDER_DEG, S3_SATURATED_BOW = -29.0, -0.9
S3_SETTLING_PAPER_S = 8.5          # "settles in about 8 s"
S3_SETTLING_MAX_S = 10.0           # what the tests hold the turn to
S3_RUDDER_SLOWER_FACTOR = 1.3      # "allocation is faster than the rudder alone"
PAPER_GAINS_SETTLING_MAX_S = 10.0

# The physical floor of scenario 3's 90 deg turn at 0.4 m/s: bang-bang with all the authority of
# both actuators and no damping.
S3_TURN_RAD, S3_SPEED = math.radians(90.0), 0.4
BANG_BANG_S3 = bang_bang_time(VehicleModel().m33, S3_TURN_RAD, VehicleModel().tau_max(S3_SPEED))

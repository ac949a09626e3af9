"""The AUV heading loop as FMUs, in three parts, each importing only the ones before it:

- ``fmukit``: a generic toolkit that turns a plain Python model into an FMI 2.0 co-simulation FMU
  on pythonfmu (variables, the slave, pythonfmu's workarounds, the native layer, the bundled
  runtime); it knows no vehicle;
- ``models``: the AUV's plain models (physics, plant, laws, allocation, reference, planner); no FMI;
- ``fmus``: one module per FMU joining a model to the toolkit; ``registry`` lists them.

docs/architecture.md says why, and where a new controller goes.
"""

from .registry import NAMES as FMU_NAMES  # the FMUs this project builds (registry.py: the one list)

"""Models of the AUV heading loop: physics, plant, controllers, allocators, reference, FMU wrappers.

The plain-Python models (``plant``, ``smc``, ``pid``, ``allocation``, ``reference``) run without
FMI; ``fmus`` wraps each as an FMI 2.0 co-simulation slave for pythonfmu (see build_fmus.py).
"""

from .registry import NAMES as FMU_NAMES  # the FMUs this project builds (registry.py: the one list)

"""Models of the AUV heading loop: physics, plant, controllers, allocators, reference, FMU wrappers.

The plain-Python models (``plant``, ``smc``, ``pid``, ``allocation``, ``reference``) run without
FMI; ``fmus`` wraps each as an FMI 2.0 co-simulation slave for pythonfmu (see build_fmus.py).
"""

# The FMUs this project builds, one per model (build_fmus.py builds them, fmus.py defines them).
FMU_NAMES = ("Plant", "SMC", "Allocator", "RudderAllocator", "PID", "Reference")

"""The AUV heading loop's plain Python models: the physics, the plant, the control laws, the
allocators, the reference and its planner. They run without FMI and import none of it
(tests/test_layout.py); each declares its parameters once, in its dataclass (``parameters``)."""

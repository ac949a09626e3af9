"""Export and interop: the closed loop as a container FMU (``container``), and other masters run
on the same system for comparison (``interop``: libcosim). SSP export is in systems/ssp.py."""

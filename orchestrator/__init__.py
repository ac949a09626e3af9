"""A fixed-step co-simulation master on fmpy, in libcosim's roles:

- ``system``     the system-structure file (SSP-like JSON) and its schema check;
- ``validate``   checks against the FMUs' model descriptions, before anything is instantiated;
- ``execution``  one run: instantiate, initialize, step, clean up (the one obvious path);
- ``algorithm``  how components step (Gauss-Seidel, Jacobi) and how values move (the plan);
- ``observers``  who records (the MCAP log, the progress bar);
- ``manipulators`` who changes inputs over time (the system file's events);
- ``slave``      one FMU instance behind preallocated value arrays;
- ``mcap_tools`` reading logs back, and recovering a killed run's log;
- ``cli``        ``python -m orchestrator``.
"""
__version__ = "0.1.0"

"""A plain Python model as an FMI 2.0 co-simulation FMU, on pythonfmu; it knows no vehicle.

- ``variables``: a model's variables declared once (``Var``), the SI units, and the variables
  read from a parameter dataclass (``parameters_of``, ``construct``);
- ``slave``: ``ModelSlave``, the Fmi2Slave that registers them, checks parameters and inputs,
  refuses with a message naming the variable, and writes the full modelDescription; ``table``:
  the variables a class makes once (value references, start values, the value store's layout);
- ``workarounds``: every pythonfmu 0.7 workaround, and the native FMI-to-Python layer
  (``native/``: the loader, the value store, the out-of-process model server) built into an FMU;
- ``sources``: the files an FMU's module needs, and their hash (one FMU, one hash);
- ``bundle``: a self-contained FMU's own Python runtime.
"""

"""A bare Python FMI host: ctypes only, no fmpy, nothing imported of its own. ``build_fmus.py
--check-runtime --host-python PATH`` runs it in that Python to say what a Python host does with
the FMUs; the tests run it with ``python -I -S`` (no site-packages, as OMSimulator's venv has them).

    python py_host.py DIR MODEL_ID GUID [--import MODULE ...] [--fake-numpy VERSION] [--dump-modules FILE]

Instantiates the unpacked FMU in DIR, initialises it and takes 10 steps of 0.01 s; prints the FMU's
log on stderr and "ok" on stdout; exit 0 if every call succeeded, 1 if the instance was refused
(NULL) or a call failed. ``--import`` first imports a module of the host's own (as fmpy imports
numpy); ``--fake-numpy`` puts a module named numpy of that version into sys.modules, as a host
that has imported another numpy would have it. ``--dump-modules`` writes, after the run, what the
process imported and mapped as JSON (``modules``: [name, file]; ``libraries``: the shared objects in
/proc/self/maps): build_fmus.py --self-contained measures with it what an FMU's bundle must hold.
"""
import ctypes
import sys
import types
from pathlib import Path

LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
ALLOC = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t)
FREE = ctypes.CFUNCTYPE(None, ctypes.c_void_p)
STEP_FINISHED = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int)


class Callbacks(ctypes.Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOC), ("freeMemory", FREE),
                ("stepFinished", STEP_FINISHED), ("componentEnvironment", ctypes.c_void_p)]


def main(argv):
    folder, model_id, guid = argv[1], argv[2], argv[3]
    for k, word in enumerate(argv):
        if word == "--import":
            try:
                __import__(argv[k + 1])
            except ImportError:
                pass  # the host has none: nothing of it is in the process
    if "--fake-numpy" in argv:
        fake = types.ModuleType("numpy")
        fake.__version__ = argv[argv.index("--fake-numpy") + 1]
        sys.modules["numpy"] = fake
    libc = ctypes.CDLL(None)
    libc.calloc.restype, libc.calloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t, ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]

    @LOGGER
    def log(env, name, status, category, message):
        sys.stderr.write(f"[{status}] {message.decode(errors='replace')}\n")

    callbacks = Callbacks(log, ALLOC(libc.calloc), FREE(libc.free), STEP_FINISHED(), None)
    fmu = ctypes.CDLL(str(Path(folder) / "binaries" / "linux64" / f"{model_id}.so"))
    fmu.fmi2Instantiate.restype = ctypes.c_void_p
    fmu.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                    ctypes.POINTER(Callbacks), ctypes.c_int, ctypes.c_int]
    uri = (Path(folder) / "resources").resolve().as_uri().encode()
    c = fmu.fmi2Instantiate(b"pyhost", 1, guid.encode(), uri, ctypes.byref(callbacks), 0, 1)
    if not c:
        print("refused", file=sys.stderr)
        return 1
    c = ctypes.c_void_p(c)
    if hasattr(fmu, "fmu_runtime_mode"):  # how the FMU runs here, in its own words (--check-runtime)
        fmu.fmu_runtime_mode.restype = ctypes.c_char_p
        print(f"[mode] {fmu.fmu_runtime_mode().decode()}", file=sys.stderr)
    fmu.fmi2SetupExperiment.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                                        ctypes.c_int, ctypes.c_double]
    fmu.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    for s in (fmu.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), fmu.fmi2EnterInitializationMode(c),
              fmu.fmi2ExitInitializationMode(c)):
        if s > 1:
            return 1
    for k in range(10):
        if fmu.fmi2DoStep(c, k * 0.01, 0.01, 1) > 1:
            return 1
    fmu.fmi2Terminate(c)
    fmu.fmi2FreeInstance(c)
    if "--dump-modules" in argv:
        import json
        with open("/proc/self/maps") as maps:
            libraries = sorted({line.split(None, 5)[5].strip() for line in maps
                                if len(line.split(None, 5)) == 6 and ".so" in line.split(None, 5)[5]})
        modules = sorted((name, getattr(module, "__file__", None)) for name, module in list(sys.modules.items()))
        with open(argv[argv.index("--dump-modules") + 1], "w") as out:
            json.dump({"modules": modules, "libraries": libraries}, out)
    print("ok")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

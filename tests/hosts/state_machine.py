"""A host that walks an FMU through FMI 2.0's co-simulation state machine, the allowed calls and
the refused ones, and prints what each returned and said as JSON (tests/fmus/test_state_machine.py runs
it in process and out of process).

    python state_machine.py PLANT.fmu
"""
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
from fmpy import calloc, free
fmu_path = sys.argv[1]
md = read_model_description(fmu_path)
vr = {v.name: v.valueReference for v in md.modelVariables}
said = []
slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu_path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="sm")
def logger(component, instance, status, category, message):
    said.append(message.decode())
callbacks = fmi2CallbackFunctions()
callbacks.logger = fmi2CallbackLoggerTYPE(logger)
callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
slave.instantiate(loggingOn=True, callbacks=callbacks)
steps = []
def do(label, f, *args):
    del said[:]
    try:
        out = f(*args)
        status = "ok"
    except FMICallException as err:
        out, status = None, f"refused {err.status}"
    steps.append([label, status, out if isinstance(out, (list, float, int)) else None,
                  [m for m in said if "runs out of process" not in m]])
do("get before init", slave.getReal, [vr["psi"]])
do("setup", slave.setupExperiment, None, 0.0)
do("set parameter instantiated", slave.setReal, [vr["T_U"]], [4.0])
do("enter", slave.enterInitializationMode)
do("enter again", slave.enterInitializationMode)
do("exit", slave.exitInitializationMode)
do("setup in step mode", slave.setupExperiment, None, 0.0)
do("set fixed parameter in step mode", slave.setReal, [vr["T_U"]], [9.0])
do("parameter unchanged", slave.getReal, [vr["T_U"]])
do("set output", slave.setReal, [vr["psi"]], [1.0])
do("set input", slave.setReal, [vr["delta_cmd"]], [0.1])
do("step", slave.doStep, 0.0, 0.01)
do("step back in time", slave.doStep, 0.0, 0.01)
do("step skipping ahead", slave.doStep, 0.05, 0.01)
do("step on", slave.doStep, 0.01, 0.01)
do("terminate", slave.terminate)
do("set input after terminate", slave.setReal, [vr["delta_cmd"]], [0.2])
do("step after terminate", slave.doStep, 0.02, 0.01)
do("get after terminate", slave.getReal, [vr["psi"]])
do("reset", slave.reset)
do("setup after reset", slave.setupExperiment, None, 0.0)
do("enter after reset", slave.enterInitializationMode)
slave.freeInstance()
print(json.dumps(steps))

/* The host's side of an FMU run out of process (fmi2_remote.c): the same FMI functions, on a
 * model process of the instance's own. */
#ifndef FMI2_REMOTE_H
#define FMI2_REMOTE_H

#include "fmi2Functions.h"

/* Internal to the FMU's binary: only the fmi2 functions are its interface. */
#pragma GCC visibility push(hidden)

/* folder: this binary's folder (fmu_server is there); binary: this binary's path. */
fmi2Component remote_instantiate(const char *folder, const char *binary, fmi2String name, fmi2String guid,
                                 fmi2String resources, const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                                 fmi2Boolean loggingOn);
void remote_fmi2FreeInstance(fmi2Component c);
fmi2Status remote_fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]);
fmi2Status remote_fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                                      fmi2Boolean stopDef, fmi2Real t1);
fmi2Status remote_fmi2EnterInitializationMode(fmi2Component c);
fmi2Status remote_fmi2ExitInitializationMode(fmi2Component c);
fmi2Status remote_fmi2Terminate(fmi2Component c);
fmi2Status remote_fmi2Reset(fmi2Component c);
fmi2Status remote_fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]);
fmi2Status remote_fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]);
fmi2Status remote_fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]);
fmi2Status remote_fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]);
fmi2Status remote_fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]);
fmi2Status remote_fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]);
fmi2Status remote_fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]);
fmi2Status remote_fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]);
fmi2Status remote_fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior);
fmi2Status remote_fmi2CancelStep(fmi2Component c);
fmi2Status remote_fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v);
fmi2Status remote_fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v);
fmi2Status remote_fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v);
fmi2Status remote_fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v);
fmi2Status remote_fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v);
/* which: 0 GetFMUstate, 1 SetFMUstate, 2 FreeFMUstate, 3 SerializedFMUstateSize, 4 SerializeFMUstate,
 * 5 DeSerializeFMUstate, 6 GetDirectionalDerivative, 7 SetRealInputDerivatives,
 * 8 GetRealOutputDerivatives */
fmi2Status remote_unsupported(fmi2Component c, int which);

#pragma GCC visibility pop

#endif

/* A minimal FMI 2.0 co-simulation host in C, for the tests: no Python anywhere in it.
 *
 *   fmi_host DIR MODEL_ID GUID STEPS H [options]
 *     DIR          the unpacked FMU (binaries/linux64/MODEL_ID.so, resources/)
 *     --set VR:T:V a start value before initialization (T: r real, i integer, b boolean, s string)
 *     --out VR,... the Real variables printed after every step
 *     --repeat N   instantiate, run, free N times in this process
 *     --refused    expect exitInitializationMode to fail (a bad parameter); exit 0 if it does
 *     --misuse     after the run: NULL arrays must be fmi2Error, the status queries answer the last
 *                  step, fmi2Reset and the same run again must give the same values bit for bit,
 *                  and an instance with a wrong GUID must be refused (NULL)
 *
 * Prints "t,v1,v2,..." per step on stdout (%.17g), the FMU's log on stderr; exits 0 when every
 * call behaved as expected, 1 otherwise.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%d %s] %s: ", (int)status, category ? category : "", name ? name : "");
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

static char *file_uri(const char *path)
{
    static const char *keep = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-._~/";
    char *out = malloc(3 * strlen(path) + 8), *o = out;
    o += sprintf(o, "file://");
    for (const unsigned char *p = (const unsigned char *)path; *p; p++) {
        if (strchr(keep, *p))
            *o++ = (char)*p;
        else
            o += sprintf(o, "%%%02X", *p);
    }
    *o = '\0';
    return out;
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); if (!name) { fprintf(stderr, "missing %s\n", #name); return 1; }

int main(int argc, char **argv)
{
    if (argc < 6) {
        fprintf(stderr, "usage: fmi_host DIR MODEL_ID GUID STEPS H [--set VR:T:V] [--out VR,...] [--repeat N] [--refused]\n");
        return 2;
    }
    const char *dir = argv[1], *id = argv[2], *guid = argv[3];
    int steps = atoi(argv[4]), repeat = 1, refused = 0, misuse = 0;
    double h = atof(argv[5]);
    char *sets[256];
    int nsets = 0;
    fmi2ValueReference outs[256];
    size_t nouts = 0;
    for (int i = 6; i < argc; i++) {
        if (!strcmp(argv[i], "--set") && i + 1 < argc) sets[nsets++] = argv[++i];
        else if (!strcmp(argv[i], "--out") && i + 1 < argc) {
            char *list = strdup(argv[++i]), *save = NULL;
            for (char *p = strtok_r(list, ",", &save); p; p = strtok_r(NULL, ",", &save))
                outs[nouts++] = (fmi2ValueReference)strtoul(p, NULL, 10);
        } else if (!strcmp(argv[i], "--repeat") && i + 1 < argc) repeat = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--refused")) refused = 1;
        else if (!strcmp(argv[i], "--misuse")) misuse = 1;
    }
    char binary[8192], resources[8192];
    snprintf(binary, sizeof binary, "%s/binaries/linux64/%s.so", dir, id);
    snprintf(resources, sizeof resources, "%s/resources", dir);
    void *lib = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "cannot load %s: %s\n", binary, dlerror());
        return 1;
    }
    LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2GetReal) LOAD(fmi2SetReal) LOAD(fmi2SetInteger)
    LOAD(fmi2SetBoolean) LOAD(fmi2SetString) LOAD(fmi2Terminate) LOAD(fmi2Reset) LOAD(fmi2GetStatus)
    LOAD(fmi2GetRealStatus) LOAD(fmi2GetBooleanStatus)
    char *uri = file_uri(resources);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    int failures = 0;
    static double first[100000];  /* the first run's values, for the run after fmi2Reset */
    if (misuse && fmi2Instantiate("host", fmi2CoSimulation, "{not-this-fmu}", uri, &cb, fmi2False, fmi2True)) {
        fprintf(stderr, "an instance with a wrong GUID was not refused\n");
        failures++;
    }
    for (int r = 0; r < repeat; r++) {
        fmi2Component c = fmi2Instantiate("host", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2True);
        if (!c) {
            fprintf(stderr, "fmi2Instantiate returned NULL\n");
            return 1;
        }
        for (int pass = 0; pass < (misuse ? 2 : 1); pass++) {
        if (pass == 1 && fmi2Reset(c) != fmi2OK) {
            fprintf(stderr, "fmi2Reset failed\n");
            failures++;
            break;
        }
        if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, steps * h) > fmi2Warning) failures++;
        for (int k = 0; k < nsets; k++) {
            char *copy = strdup(sets[k]);
            char *vr_text = strtok(copy, ":"), *type = strtok(NULL, ":"), *value = strtok(NULL, "");
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(vr_text, NULL, 10);
            fmi2Status s = fmi2OK;
            if (type[0] == 'r') { fmi2Real v = strtod(value, NULL); s = fmi2SetReal(c, &vr, 1, &v); }
            else if (type[0] == 'i') { fmi2Integer v = atoi(value); s = fmi2SetInteger(c, &vr, 1, &v); }
            else if (type[0] == 'b') { fmi2Boolean v = atoi(value); s = fmi2SetBoolean(c, &vr, 1, &v); }
            else { fmi2String v = value ? value : ""; s = fmi2SetString(c, &vr, 1, &v); }
            if (s > fmi2Warning) failures++;
            free(copy);
        }
        if (fmi2EnterInitializationMode(c) > fmi2Warning) failures++;
        fmi2Status init = fmi2ExitInitializationMode(c);
        if (refused) {
            if (init != fmi2Error) {
                fprintf(stderr, "expected fmi2Error from fmi2ExitInitializationMode, got %d\n", (int)init);
                failures++;
            }
            fmi2FreeInstance(c);
            c = NULL;
            break;
        }
        if (init > fmi2Warning) failures++;
        double values[256], t = 0.0;
        for (int k = 0; k < steps && !failures; k++) {
            /* t accumulates, as the tests' Python driver does, so that both pass the same times */
            if (fmi2DoStep(c, t, h, fmi2True) > fmi2Warning) failures++;
            t += h;
            if (nouts && fmi2GetReal(c, outs, nouts, values) > fmi2Warning) failures++;
            for (size_t j = 0; misuse && j < nouts && (size_t)k * nouts + j < 100000; j++) {
                double *kept = &first[(size_t)k * nouts + j];
                if (pass == 0)
                    *kept = values[j];
                else if (memcmp(kept, &values[j], sizeof *kept) != 0) {
                    fprintf(stderr, "after fmi2Reset step %d differs: %.17g, first %.17g\n", k, values[j], *kept);
                    failures++;
                }
            }
            if (r == 0 && pass == 0) {
                printf("%.17g", t);
                for (size_t j = 0; j < nouts; j++)
                    printf(",%.17g", values[j]);
                printf("\n");
            }
        }
        if (misuse && pass == 0 && nouts) {
            fmi2Status st = fmi2Error;
            fmi2Real last = -1.0;
            fmi2Boolean ended = fmi2True;
            if (fmi2GetReal(c, NULL, 1, values) != fmi2Error || fmi2GetReal(c, outs, 1, NULL) != fmi2Error ||
                fmi2SetReal(c, outs, 1, NULL) != fmi2Error || fmi2SetString(c, outs, 1, NULL) != fmi2Error) {
                fprintf(stderr, "a NULL array was not refused with fmi2Error\n");
                failures++;
            }
            if (fmi2GetStatus(c, fmi2DoStepStatus, &st) != fmi2OK || st != fmi2OK ||
                fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &last) != fmi2OK || last != t ||
                fmi2GetBooleanStatus(c, fmi2Terminated, &ended) != fmi2OK || ended != fmi2False ||
                fmi2GetStatus(c, fmi2DoStepStatus, NULL) != fmi2Error) {
                fprintf(stderr, "status queries: %d %.17g (t %.17g) %d\n", (int)st, last, t, (int)ended);
                failures++;
            }
        }
        }
        if (!c)
            continue;
        if (fmi2Terminate(c) > fmi2Warning) failures++;
        fmi2FreeInstance(c);
    }
    free(uri);
    dlclose(lib);
    return failures ? 1 : 0;
}

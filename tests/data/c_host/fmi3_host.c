/* fmi2_host.c's scripted mode for FMI 3.0 co-simulation FMUs, in plain C: the tests' illegal call sequences and
 * an importer's misuses, run against each platform's binary (natively, under wine64, under qemu-user).
 *
 *   fmi3_host LIBRARY RESOURCE_PATH H OUT_VRS PARAM_VR=VALUE CALLS
 *
 * CALLS (comma-separated): instantiate, enter (fmi3EnterInitializationMode), exit, step, back_step,
 * negative_step, terminate, reset, free, free_again (fmi3FreeInstance on the instance freed last), get (the Float64
 * OUT_VRS), set_param (PARAM_VR = VALUE), set_bad_vr, keep_states (two fmi3GetFMUState never freed, left for
 * fmi3FreeInstance), state_free_again (a state freed twice). Prints each call's status, "call status" a line.
 * The instantiation token is the environment's FMU_TOKEN. */
#include "loader.h"
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

static void say(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    fprintf(stderr, "[%d %s] %s\n", (int)status, category ? category : "", message);
}

#define LOAD(name)                                                                                                 \
    name##TYPE *name = (name##TYPE *)lib_symbol(lib, #name);                                                      \
    if (!name) {                                                                                                   \
        fprintf(stderr, "missing %s\n", #name);                                                                   \
        return 3;                                                                                                  \
    }

int main(int argc, char **argv) {
    if (argc != 7) {
        fprintf(stderr, "usage: %s LIBRARY RESOURCE_PATH H OUT_VRS PARAM_VR=VALUE CALLS\n", argv[0]);
        return 2;
    }
    void *lib = lib_open(argv[1]);
    if (!lib) {
        fprintf(stderr, "cannot load %s: %s\n", argv[1], lib_error());
        return 3;
    }
    LOAD(fmi3InstantiateCoSimulation) LOAD(fmi3FreeInstance) LOAD(fmi3EnterInitializationMode)
    LOAD(fmi3ExitInitializationMode) LOAD(fmi3DoStep) LOAD(fmi3GetFloat64) LOAD(fmi3SetFloat64) LOAD(fmi3Terminate)
    LOAD(fmi3Reset) LOAD(fmi3GetFMUState) LOAD(fmi3FreeFMUState)
    const char *token = getenv("FMU_TOKEN") ? getenv("FMU_TOKEN") : "";
    double h = strtod(argv[3], NULL), t = 0.0, out[64];
    fmi3ValueReference outs[64];
    size_t n_out = 0;
    for (char *tok = strtok(argv[4], ","); tok && n_out < 64; tok = strtok(NULL, ","))
        outs[n_out++] = (fmi3ValueReference)strtoul(tok, NULL, 10);
    char *eq = strchr(argv[5], '=');
    if (!eq) return 2;
    *eq = '\0';
    fmi3ValueReference param = (fmi3ValueReference)strtoul(argv[5], NULL, 10);
    double param_value = strtod(eq + 1, NULL);
    fmi3Instance c = NULL, freed = NULL;
    char *calls = strdup(argv[6]);
    for (char *call = strtok(calls, ","); call; call = strtok(NULL, ",")) {
        int st = 0;
        fmi3Boolean event, terminate, early;
        fmi3Float64 last;
        if (!strcmp(call, "instantiate")) {
            c = fmi3InstantiateCoSimulation("scripted", token, argv[2], false, true, false, false, NULL, 0, NULL, say,
                                            NULL);
            st = c ? 0 : 3;
        } else if (!strcmp(call, "enter")) st = fmi3EnterInitializationMode(c, false, 0.0, 0.0, false, 0.0);
        else if (!strcmp(call, "exit")) st = fmi3ExitInitializationMode(c);
        else if (!strcmp(call, "step")) {
            st = fmi3DoStep(c, t, h, true, &event, &terminate, &early, &last);
            if (st == 0) t += h;
        } else if (!strcmp(call, "back_step")) st = fmi3DoStep(c, t - h, h, true, &event, &terminate, &early, &last);
        else if (!strcmp(call, "negative_step")) st = fmi3DoStep(c, t, -h, true, &event, &terminate, &early, &last);
        else if (!strcmp(call, "terminate")) st = fmi3Terminate(c);
        else if (!strcmp(call, "reset")) {
            st = fmi3Reset(c);
            t = 0.0;
        } else if (!strcmp(call, "free")) {
            fmi3FreeInstance(c);
            freed = c;
            c = NULL;
        } else if (!strcmp(call, "free_again")) fmi3FreeInstance(freed);
        else if (!strcmp(call, "keep_states")) {
            fmi3FMUState a = NULL, b = NULL;
            st = fmi3GetFMUState(c, &a);
            if (st == 0) st = fmi3GetFMUState(c, &b);
        } else if (!strcmp(call, "state_free_again")) {
            fmi3FMUState s = NULL, copy;
            st = fmi3GetFMUState(c, &s);
            copy = s;
            if (st == 0) st = fmi3FreeFMUState(c, &s);
            if (st == 0) st = fmi3FreeFMUState(c, &copy); /* the importer's stale copy of the pointer */
        } else if (!strcmp(call, "get")) st = fmi3GetFloat64(c, outs, n_out, out, n_out);
        else if (!strcmp(call, "set_param")) st = fmi3SetFloat64(c, &param, 1, &param_value, 1);
        else if (!strcmp(call, "set_bad_vr")) {
            fmi3ValueReference bad = 100000;
            double v = 1.0;
            st = fmi3SetFloat64(c, &bad, 1, &v, 1);
        } else {
            fprintf(stderr, "unknown call %s\n", call);
            return 2;
        }
        printf("%s %d\n", call, st);
        fflush(stdout);
    }
    free(calls);
    lib_close(lib);
    return 0;
}

/* A minimal FMI 2.0 co-simulation host in plain C, with no Python in the process: the tests compile it and run
 * it with a scrubbed environment to check that an FMU's binary loads and runs on its own.
 *
 *   fmi2_host LIBRARY RESOURCE_URI STEPS H OUT_VRS [VR=VALUE ...] [--script CALLS]
 *
 * Loads LIBRARY with dlopen(RTLD_NOW | RTLD_LOCAL), then twice (instantiate, run, free, to check that an instance
 * can be freed and another made in the same process): instantiates, sets each real VR=VALUE (before
 * initialization: parameters and inputs), initializes at t = 0, does STEPS steps of H, and prints the reals
 * OUT_VRS (comma-separated) after the last step as one line of C99 hex floats ("%a"), exactly.
 *
 * With --script, runs the FMI calls named in CALLS (comma-separated: instantiate, setup, enter, exit, step,
 * back_step, negative_step, terminate, reset, free, get, set_param, set_bad_vr) on one instance and prints each
 * call's status, one per line ("call status"): the tests' illegal call sequences, from C. The misuses a
 * hostile or buggy importer commits: free_again (fmi2FreeInstance on the instance freed last), keep_states (two
 * fmi2GetFMUstate never freed, left for fmi2FreeInstance), state_free_again (a state freed twice), cross (this
 * library's fmi2DoStep and fmi2GetReal on an instance of the FMU in OTHER_LIBRARY, OTHER_RESOURCES, OTHER_GUID).
 *
 * The GUID passed to fmi2Instantiate is the environment's FMU_GUID.
 */
#include "loader.h"
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s %d %s] ", name ? name : "", (int)status, category ? category : "");
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

#define LOAD(name)                                                                                                 \
    name##TYPE *name = (name##TYPE *)lib_symbol(lib, #name);                                                      \
    if (!name) {                                                                                                   \
        fprintf(stderr, "missing %s\n", #name);                                                                   \
        return 3;                                                                                                  \
    }

static int fail(const char *what, int status) {
    fprintf(stderr, "%s returned %d\n", what, status);
    return 4;
}

int main(int argc, char **argv) {
    if (argc < 6) {
        fprintf(stderr, "usage: %s LIBRARY RESOURCE_URI STEPS H OUT_VRS [VR=VALUE ...] [--script CALLS]\n", argv[0]);
        return 2;
    }
    void *lib = lib_open(argv[1]);
    if (!lib) {
        fprintf(stderr, "cannot load %s: %s\n", argv[1], lib_error());
        return 3;
    }
    LOAD(fmi2Instantiate) LOAD(fmi2FreeInstance) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2GetReal) LOAD(fmi2SetReal) LOAD(fmi2Terminate)
    LOAD(fmi2Reset) LOAD(fmi2GetFMUstate) LOAD(fmi2FreeFMUstate)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    const char *guid = getenv("FMU_GUID") ? getenv("FMU_GUID") : "";
    long steps = strtol(argv[3], NULL, 10);
    double h = strtod(argv[4], NULL);
    fmi2ValueReference outs[64];
    size_t n_out = 0;
    for (char *tok = strtok(argv[5], ","); tok && n_out < 64; tok = strtok(NULL, ","))
        outs[n_out++] = (fmi2ValueReference)strtoul(tok, NULL, 10);
    const char *script = NULL;
    int n_sets = 0;
    fmi2ValueReference set_vr[64];
    fmi2Real set_value[64];
    for (int i = 6; i < argc; i++) {
        if (strcmp(argv[i], "--script") == 0 && i + 1 < argc) {
            script = argv[++i];
            continue;
        }
        char *eq = strchr(argv[i], '=');
        if (!eq || n_sets >= 64) return 2;
        *eq = '\0';
        set_vr[n_sets] = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
        set_value[n_sets++] = strtod(eq + 1, NULL);
    }

    if (script) { /* one instance, the calls in order, each status printed */
        fmi2Component c = NULL, freed = NULL;
        char *calls = strdup(script);
        double t = 0.0, out[64];
        for (char *call = strtok(calls, ","); call; call = strtok(NULL, ",")) {
            int st = 0;
            if (!strcmp(call, "instantiate")) {
                c = fmi2Instantiate("scripted", fmi2CoSimulation, guid, argv[2], &cb, fmi2False, fmi2True);
                st = c ? 0 : 3;
            } else if (!strcmp(call, "setup")) st = fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
            else if (!strcmp(call, "enter")) st = fmi2EnterInitializationMode(c);
            else if (!strcmp(call, "exit")) st = fmi2ExitInitializationMode(c);
            else if (!strcmp(call, "step")) {
                st = fmi2DoStep(c, t, h, fmi2True);
                if (st == 0) t += h;
            } else if (!strcmp(call, "back_step")) st = fmi2DoStep(c, t - h, h, fmi2True);
            else if (!strcmp(call, "negative_step")) st = fmi2DoStep(c, t, -h, fmi2True);
            else if (!strcmp(call, "terminate")) st = fmi2Terminate(c);
            else if (!strcmp(call, "reset")) {
                st = fmi2Reset(c);
                t = 0.0;
            } else if (!strcmp(call, "free")) {
                fmi2FreeInstance(c);
                freed = c;
                c = NULL;
            } else if (!strcmp(call, "free_again")) fmi2FreeInstance(freed);
            else if (!strcmp(call, "keep_states")) {
                fmi2FMUstate a = NULL, b = NULL;
                st = fmi2GetFMUstate(c, &a);
                if (st == 0) st = fmi2GetFMUstate(c, &b);
            } else if (!strcmp(call, "state_free_again")) {
                fmi2FMUstate s = NULL, copy;
                st = fmi2GetFMUstate(c, &s);
                copy = s;
                if (st == 0) st = fmi2FreeFMUstate(c, &s);
                if (st == 0) st = fmi2FreeFMUstate(c, &copy); /* the importer's stale copy of the pointer */
            } else if (!strcmp(call, "cross")) {
                void *other = lib_open(getenv("OTHER_LIBRARY"));
                if (!other) {
                    fprintf(stderr, "cannot load the other library: %s\n", lib_error());
                    return 3;
                }
                fmi2InstantiateTYPE *inst2 = (fmi2InstantiateTYPE *)lib_symbol(other, "fmi2Instantiate");
                fmi2FreeInstanceTYPE *free2 = (fmi2FreeInstanceTYPE *)lib_symbol(other, "fmi2FreeInstance");
                fmi2Component o = inst2("other", fmi2CoSimulation, getenv("OTHER_GUID"), getenv("OTHER_RESOURCES"),
                                        &cb, fmi2False, fmi2True);
                if (!o) return fail("the other fmi2Instantiate", -1);
                int s1 = fmi2DoStep(o, t, h, fmi2True), s2 = fmi2GetReal(o, outs, n_out, out);
                st = s1 > s2 ? s1 : s2;
                free2(o);
                lib_close(other);
            } else if (!strcmp(call, "get")) st = fmi2GetReal(c, outs, n_out, out);
            else if (!strcmp(call, "set_param")) st = fmi2SetReal(c, set_vr, (size_t)n_sets, set_value);
            else if (!strcmp(call, "set_bad_vr")) {
                fmi2ValueReference bad = 100000;
                fmi2Real v = 1.0;
                st = fmi2SetReal(c, &bad, 1, &v);
            } else {
                fprintf(stderr, "unknown call %s\n", call);
                return 2;
            }
            printf("%s %d\n", call, st);
            fflush(stdout);
        }
        free(calls);
        return 0;
    }

    char first[4096] = "", line[4096];
    for (int round = 0; round < 2; round++) {
        fmi2Component c = fmi2Instantiate("host", fmi2CoSimulation, guid, argv[2], &cb, fmi2False, fmi2True);
        if (!c) return fail("fmi2Instantiate", -1);
        int st;
        if ((st = fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0)) > fmi2Warning)
            return fail("fmi2SetupExperiment", st);
        if (n_sets && (st = fmi2SetReal(c, set_vr, (size_t)n_sets, set_value)) > fmi2Warning)
            return fail("fmi2SetReal", st);
        if ((st = fmi2EnterInitializationMode(c)) > fmi2Warning) return fail("fmi2EnterInitializationMode", st);
        if ((st = fmi2ExitInitializationMode(c)) > fmi2Warning) return fail("fmi2ExitInitializationMode", st);
        for (long n = 0; n < steps; n++)
            if ((st = fmi2DoStep(c, n * h, h, fmi2True)) > fmi2Warning) return fail("fmi2DoStep", st);
        double out[64];
        if ((st = fmi2GetReal(c, outs, n_out, out)) > fmi2Warning) return fail("fmi2GetReal", st);
        line[0] = '\0';
        for (size_t i = 0; i < n_out; i++) {
            char v[64];
            snprintf(v, sizeof v, "%s%a", i ? " " : "", out[i]);
            strncat(line, v, sizeof line - strlen(line) - 1);
        }
        fmi2Terminate(c);
        fmi2FreeInstance(c);
        if (round == 0) strcpy(first, line);
        else if (strcmp(first, line) != 0) {
            fprintf(stderr, "the second instance differs:\n%s\n%s\n", first, line);
            return 5;
        }
    }
    printf("%s\n", line);
    lib_close(lib);
    return 0;
}

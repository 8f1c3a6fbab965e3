/* closed_loop.c for FMI 3.0 co-simulation FMUs: the same closed loop, order of calls and arguments (the URIs
 * become resource paths, the GUIDs instantiation tokens), through fmi3InstantiateCoSimulation,
 * fmi3EnterInitializationMode, fmi3SetFloat64, fmi3GetFloat64 and fmi3DoStep. Prints the same line. */
#include "loader.h"
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

typedef struct {
    void *lib;
    fmi3Instance c;
    fmi3EnterInitializationModeTYPE *enter;
    fmi3ExitInitializationModeTYPE *exit_;
    fmi3DoStepTYPE *step;
    fmi3GetFloat64TYPE *get;
    fmi3SetFloat64TYPE *set;
    fmi3FreeInstanceTYPE *free_;
} Fmu;

static void say(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)category;
    fprintf(stderr, "[%s %d] %s\n", env ? (const char *)env : "", (int)status, message);
}

static int load(Fmu *f, const char *lib, const char *resources, const char *token, const char *name) {
    f->lib = lib_open(lib);
    if (!f->lib) {
        fprintf(stderr, "cannot load %s: %s\n", lib, lib_error());
        return -1;
    }
    fmi3InstantiateCoSimulationTYPE *inst =
        (fmi3InstantiateCoSimulationTYPE *)lib_symbol(f->lib, "fmi3InstantiateCoSimulation");
    f->enter = (fmi3EnterInitializationModeTYPE *)lib_symbol(f->lib, "fmi3EnterInitializationMode");
    f->exit_ = (fmi3ExitInitializationModeTYPE *)lib_symbol(f->lib, "fmi3ExitInitializationMode");
    f->step = (fmi3DoStepTYPE *)lib_symbol(f->lib, "fmi3DoStep");
    f->get = (fmi3GetFloat64TYPE *)lib_symbol(f->lib, "fmi3GetFloat64");
    f->set = (fmi3SetFloat64TYPE *)lib_symbol(f->lib, "fmi3SetFloat64");
    f->free_ = (fmi3FreeInstanceTYPE *)lib_symbol(f->lib, "fmi3FreeInstance");
    if (!inst || !f->enter || !f->exit_ || !f->step || !f->get || !f->set || !f->free_) return -1;
    f->c = inst(name, token, resources, false, false, false, false, NULL, 0, (fmi3InstanceEnvironment)name, say,
                NULL);
    return f->c ? 0 : -1;
}

static size_t vrs(const char *text, fmi3ValueReference *out, size_t max) {
    size_t n = 0;
    char *copy = malloc(strlen(text) + 1), *tok;
    strcpy(copy, text);
    for (tok = strtok(copy, ","); tok && n < max; tok = strtok(NULL, ",")) out[n++] = (fmi3ValueReference)strtoul(tok, NULL, 10);
    free(copy);
    return n;
}

#define CHECK(call, what) if ((call) > fmi3Warning) { fprintf(stderr, "%s failed at t = %a\n", what, t); return 4; }

static fmi3Status step(Fmu *f, double t, double h) {
    fmi3Boolean event = false, terminate = false, early = false;
    fmi3Float64 last = 0.0;
    fmi3Status st = f->step(f->c, t, h, true, &event, &terminate, &early, &last);
    if (st <= fmi3Warning && (event || terminate || early || last != t + h)) {
        fprintf(stderr, "doStep at t = %a: event %d, terminate %d, early %d, last %a\n", t, event, terminate, early,
                last);
        return fmi3Error;
    }
    return st;
}

int main(int argc, char **argv) {
    if (argc != 15) {
        fprintf(stderr, "usage: see the comment at the top of closed_loop.c\n");
        return 2;
    }
    Fmu plant, ctrl;
    if (load(&plant, argv[1], argv[2], argv[3], "plant") || load(&ctrl, argv[4], argv[5], argv[6], "controller")) return 3;
    long steps = strtol(argv[7], NULL, 10);
    double h = strtod(argv[8], NULL), stop = strtod(argv[9], NULL), t = 0.0;
    fmi3ValueReference pose_out[4], pose_in[4], u_out[2], u_in[2], ctrl_out[64];
    vrs(argv[10], pose_out, 4), vrs(argv[11], pose_in, 4), vrs(argv[12], u_out, 2), vrs(argv[13], u_in, 2);
    size_t n_ctrl = vrs(argv[14], ctrl_out, 64);
    size_t at_u1 = 0, at_u2 = 0;
    for (size_t i = 0; i < n_ctrl; i++) {
        if (ctrl_out[i] == u_out[0]) at_u1 = i;
        if (ctrl_out[i] == u_out[1]) at_u2 = i;
    }
    double pose[4], outs[64], u[2];
    CHECK(plant.enter(plant.c, false, 0.0, 0.0, true, stop), "plant enter")
    CHECK(ctrl.enter(ctrl.c, false, 0.0, 0.0, true, stop), "controller enter")
    CHECK(plant.get(plant.c, pose_out, 4, pose, 4), "plant get")
    CHECK(ctrl.set(ctrl.c, pose_in, 4, pose, 4), "controller set")
    CHECK(ctrl.get(ctrl.c, ctrl_out, n_ctrl, outs, n_ctrl), "controller get")
    CHECK(ctrl.get(ctrl.c, ctrl_out, n_ctrl, outs, n_ctrl), "controller get") /* read again as the plant's source */
    u[0] = outs[at_u1], u[1] = outs[at_u2];
    CHECK(plant.set(plant.c, u_in, 2, u, 2), "plant set")
    CHECK(plant.get(plant.c, pose_out, 4, pose, 4), "plant get")
    CHECK(plant.exit_(plant.c), "plant exit")
    CHECK(ctrl.exit_(ctrl.c), "controller exit")
    CHECK(plant.get(plant.c, pose_out, 4, pose, 4), "plant get")
    CHECK(ctrl.get(ctrl.c, ctrl_out, n_ctrl, outs, n_ctrl), "controller get")
    for (long n = 0; n < steps; n++) {
        t = 0.0 + n * h;
        CHECK(ctrl.set(ctrl.c, pose_in, 4, pose, 4), "controller set")
        CHECK(ctrl.get(ctrl.c, ctrl_out, n_ctrl, outs, n_ctrl), "controller get")
        u[0] = outs[at_u1], u[1] = outs[at_u2];
        CHECK(plant.set(plant.c, u_in, 2, u, 2), "plant set")
        CHECK(step(&plant, t, h), "plant doStep")
        CHECK(step(&ctrl, t, h), "controller doStep")
        CHECK(plant.get(plant.c, pose_out, 4, pose, 4), "plant get")
    }
    printf("%a %a %a %a %a %a\n", pose[0], pose[1], pose[2], pose[3], u[0], u[1]);
    plant.free_(plant.c);
    ctrl.free_(ctrl.c);
    lib_close(plant.lib);
    lib_close(ctrl.lib);
    return 0;
}

/* The closed loop of carcosim's system (a plant and a controller FMU, FMI 2.0) in plain C, with carcosim's
 * Gauss-Seidel order of calls, for running the native FMUs where carcosim cannot go (Windows under wine, aarch64
 * under qemu-user): the tests compare what it prints with carcosim's own run, bit for bit.
 *
 *   closed_loop PLANT_LIB PLANT_URI PLANT_GUID CTRL_LIB CTRL_URI CTRL_GUID STEPS H STOP
 *               POSE_OUT_VRS POSE_IN_VRS U_OUT_VRS U_IN_VRS CTRL_OUT_VRS
 *
 * POSE_OUT_VRS: the plant's x, y, theta, phi; POSE_IN_VRS: the controller's; U_OUT_VRS: the controller's u1, u2;
 * U_IN_VRS: the plant's; CTRL_OUT_VRS: every output of the controller, read at each evaluation (as carcosim
 * does). Initialization as carcosim's master: setup (start 0, STOP), enter; the controller gets the pose and is
 * read, the plant gets u (the controller read again, as its source) and is read; exit; both read. Each step at t = n H: the controller gets the pose and is
 * read, the plant gets u, the plant steps, the controller steps, the plant is read. Prints, after the last step,
 * the plant's pose and the last u as C99 hex floats, one line.
 */
#include "loader.h"
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef struct {
    void *lib;
    fmi2Component c;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_;
    fmi2DoStepTYPE *step;
    fmi2GetRealTYPE *get;
    fmi2SetRealTYPE *set;
    fmi2FreeInstanceTYPE *free_;
} Fmu;

static void say(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                fmi2String message, ...) {
    (void)env, (void)category;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s %d] ", name ? name : "", (int)status);
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static int load(Fmu *f, const char *lib, const char *uri, const char *guid, const char *name) {
    static fmi2CallbackFunctions cb = {say, calloc, free, NULL, NULL};
    f->lib = lib_open(lib);
    if (!f->lib) {
        fprintf(stderr, "cannot load %s: %s\n", lib, lib_error());
        return -1;
    }
    fmi2InstantiateTYPE *inst = (fmi2InstantiateTYPE *)lib_symbol(f->lib, "fmi2Instantiate");
    f->setup = (fmi2SetupExperimentTYPE *)lib_symbol(f->lib, "fmi2SetupExperiment");
    f->enter = (fmi2EnterInitializationModeTYPE *)lib_symbol(f->lib, "fmi2EnterInitializationMode");
    f->exit_ = (fmi2ExitInitializationModeTYPE *)lib_symbol(f->lib, "fmi2ExitInitializationMode");
    f->step = (fmi2DoStepTYPE *)lib_symbol(f->lib, "fmi2DoStep");
    f->get = (fmi2GetRealTYPE *)lib_symbol(f->lib, "fmi2GetReal");
    f->set = (fmi2SetRealTYPE *)lib_symbol(f->lib, "fmi2SetReal");
    f->free_ = (fmi2FreeInstanceTYPE *)lib_symbol(f->lib, "fmi2FreeInstance");
    if (!inst || !f->setup || !f->enter || !f->exit_ || !f->step || !f->get || !f->set || !f->free_) return -1;
    f->c = inst(name, fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
    return f->c ? 0 : -1;
}

static size_t vrs(const char *text, fmi2ValueReference *out, size_t max) {
    size_t n = 0;
    char *copy = malloc(strlen(text) + 1), *tok;
    strcpy(copy, text);
    for (tok = strtok(copy, ","); tok && n < max; tok = strtok(NULL, ",")) out[n++] = (fmi2ValueReference)strtoul(tok, NULL, 10);
    free(copy);
    return n;
}

#define CHECK(call, what) if ((call) > fmi2Warning) { fprintf(stderr, "%s failed at t = %a\n", what, t); return 4; }

int main(int argc, char **argv) {
    if (argc != 15) {
        fprintf(stderr, "usage: see the comment at the top of closed_loop.c\n");
        return 2;
    }
    Fmu plant, ctrl;
    if (load(&plant, argv[1], argv[2], argv[3], "plant") || load(&ctrl, argv[4], argv[5], argv[6], "controller")) return 3;
    long steps = strtol(argv[7], NULL, 10);
    double h = strtod(argv[8], NULL), stop = strtod(argv[9], NULL), t = 0.0;
    fmi2ValueReference pose_out[4], pose_in[4], u_out[2], u_in[2], ctrl_out[64];
    vrs(argv[10], pose_out, 4), vrs(argv[11], pose_in, 4), vrs(argv[12], u_out, 2), vrs(argv[13], u_in, 2);
    size_t n_ctrl = vrs(argv[14], ctrl_out, 64);
    size_t at_u1 = 0, at_u2 = 0;
    for (size_t i = 0; i < n_ctrl; i++) {
        if (ctrl_out[i] == u_out[0]) at_u1 = i;
        if (ctrl_out[i] == u_out[1]) at_u2 = i;
    }
    double pose[4], outs[64], u[2];
    CHECK(plant.setup(plant.c, fmi2False, 0.0, 0.0, fmi2True, stop), "plant setup")
    CHECK(plant.enter(plant.c), "plant enter")
    CHECK(ctrl.setup(ctrl.c, fmi2False, 0.0, 0.0, fmi2True, stop), "controller setup")
    CHECK(ctrl.enter(ctrl.c), "controller enter")
    /* initialization, in evaluation order: the controller (fed by the plant), then the plant */
    CHECK(plant.get(plant.c, pose_out, 4, pose), "plant get")
    CHECK(ctrl.set(ctrl.c, pose_in, 4, pose), "controller set")
    CHECK(ctrl.get(ctrl.c, ctrl_out, n_ctrl, outs), "controller get")
    CHECK(ctrl.get(ctrl.c, ctrl_out, n_ctrl, outs), "controller get") /* read again as the plant's source */
    u[0] = outs[at_u1], u[1] = outs[at_u2];
    CHECK(plant.set(plant.c, u_in, 2, u), "plant set")
    CHECK(plant.get(plant.c, pose_out, 4, pose), "plant get")
    CHECK(plant.exit_(plant.c), "plant exit")
    CHECK(ctrl.exit_(ctrl.c), "controller exit")
    CHECK(plant.get(plant.c, pose_out, 4, pose), "plant get")
    CHECK(ctrl.get(ctrl.c, ctrl_out, n_ctrl, outs), "controller get")
    for (long n = 0; n < steps; n++) {
        t = 0.0 + n * h;
        CHECK(ctrl.set(ctrl.c, pose_in, 4, pose), "controller set")
        CHECK(ctrl.get(ctrl.c, ctrl_out, n_ctrl, outs), "controller get")
        u[0] = outs[at_u1], u[1] = outs[at_u2];
        CHECK(plant.set(plant.c, u_in, 2, u), "plant set")
        CHECK(plant.step(plant.c, t, h, fmi2True), "plant doStep")
        CHECK(ctrl.step(ctrl.c, t, h, fmi2True), "controller doStep")
        CHECK(plant.get(plant.c, pose_out, 4, pose), "plant get")
    }
    printf("%a %a %a %a %a %a\n", pose[0], pose[1], pose[2], pose[3], u[0], u[1]);
    plant.free_(plant.c);
    ctrl.free_(ctrl.c);
    lib_close(plant.lib);
    lib_close(ctrl.lib);
    return 0;
}

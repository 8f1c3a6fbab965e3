/* IsmcController's state (the native counterpart of IsmcControllerModel in core/control.py and of the slave
 * fmu_src/ismc_controller/IsmcController.py). */
#ifndef CARCOSIM_MODEL_H
#define CARCOSIM_MODEL_H

#include "carcosim_core.h"

typedef struct {
    /* the slave */
    double start_time;   /* from the setup of the experiment; the model starts there */
    double last[10];     /* the last finite outputs */
    int fresh;           /* last belongs to the current inputs and model state */
    int has_error;       /* input_error: the reason the outputs are stale, refused at the next doStep */
    char error[512];
    /* the model (built: the parameters were validated as a set) */
    int built;
    CcControllerParams p;
    double q[4], time, w1, dw1, Z[2];
    int started;
    int ev_valid;        /* ev is the evaluation for q and the states (evaluation()'s cache) */
    CcEvaluation ev;
} ModelState;

#endif

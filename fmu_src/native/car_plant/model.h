/* CarPlant's state (the native counterpart of CarPlantModel in core/plant.py and the slave fmu_src/car_plant). */
#ifndef CARCOSIM_MODEL_H
#define CARCOSIM_MODEL_H

#include "carcosim_core.h"

typedef struct {
    int built;       /* the parameters were validated as a set and q is the initial pose (ensure_model) */
    CcPlantParams p;
    double q[4];     /* x, y, theta, phi at the current communication point */
} ModelState;

#endif

/* The parameter structures of carcosim's C core, generated from the declarations of
 * src/carcosim/core/params.py by carcosim.fmu.cparams (python -m carcosim.fmu.cparams); do not edit. */
#ifndef CARCOSIM_PARAMS_H
#define CARCOSIM_PARAMS_H

typedef struct { /* Perturbation */
    int enabled; /* apply the perturbation P(q, t) of (36) (the FMU variable perturbation) */
    int on1; /* apply the component P1 of (36) */
    int on2; /* apply the component P2 of (36) */
    int on3; /* apply the component P3 of (36) */
    int on4; /* apply the component P4 of (36) */
    double a1; /* m/s: amplitude of P1 = a1 sin(f1 t + ph1) sin(theta) cos(theta) */
    double f1; /* rad/s: angular frequency of P1 */
    double ph1; /* rad: phase of P1 */
    double a2; /* m/s: amplitude of P2 = a2 cos(f2 t + ph2) cos(theta) sin(theta) */
    double f2; /* rad/s: angular frequency of P2 */
    double ph2; /* rad: phase of P2 */
    double a3; /* rad/s: amplitude of P3 = a3 sin(f3 t + ph3) */
    double f3; /* rad/s: angular frequency of P3 */
    double ph3; /* rad: phase of P3 */
    double a4; /* rad/s: amplitude of P4 = a4 sin(f4 t + ph4) */
    double f4; /* rad/s: angular frequency of P4 */
    double ph4; /* rad: phase of P4 */
} CcPerturbation;

typedef struct { /* ActuatorDisturbance */
    double a_u1; /* m/s: amplitude of the matched disturbance delta1 = a_u1 sin(f_u1 t + ph_u1) on u1 (0: off) */
    double f_u1; /* rad/s: angular frequency of delta1 */
    double ph_u1; /* rad: phase of delta1 */
    double a_u2; /* rad/s: amplitude of the matched disturbance delta2 = a_u2 sin(f_u2 t + ph_u2) on u2 (0: off) */
    double f_u2; /* rad/s: angular frequency of delta2 */
    double ph_u2; /* rad: phase of delta2 */
} CcActuatorDisturbance;

typedef struct { /* PlantParams */
    double L; /* m: wheelbase: distance between the rear and front axles */
    double x0; /* m: initial x of the rear-axle midpoint */
    double y0; /* m: initial y of the rear-axle midpoint */
    double theta0; /* rad: initial heading, in (-pi/2, pi/2) */
    double phi0; /* rad: initial steering angle, in (-pi/2, pi/2) */
    int substeps; /* RK4 sub-steps per communication step (input held) */
    CcPerturbation perturbation;
    CcActuatorDisturbance actuator;
    double phi_max; /* rad: steering stop: |phi| held <= phi_max like a real car's; 0 = none (the paper) */
} CcPlantParams;

typedef struct { /* PathParams */
    double t0; /* s: start time of the planned trajectory */
    double tf; /* s: end time of the planned trajectory (> t0) */
    double x_start; /* m: x of the planned start point */
    double y_start; /* m: y of the planned start point */
    double x_final; /* m: x of the planned goal (!= x_start) */
    double y_final; /* m: y of the planned goal */
} CcPathParams;

typedef struct { /* ControllerParams */
    double L; /* m: wheelbase assumed by the controller and the planner */
    CcPathParams path;
    double k1; /* 1/m: gain of zeta3 in v_c (21); p^3 + k1 p^2 + k2 p + k3 Hurwitz */
    double k2; /* 1/m2: gain of zeta2 in v_c (21) */
    double k3; /* 1/m3: gain of zeta1 in v_c (21) */
    double lambda1; /* 1/m2: coefficient of zeta1 in s0 (23); p^2 + lambda2 p + lambda1 Hurwitz */
    double lambda2; /* 1/m: coefficient of zeta2 in s0 (23) */
    double M1; /* 1/m2: switching gain of s1 (27) */
    double M2; /* 1/m2: switching gain of s2 (27) */
    int ismc; /* add the integral sliding mode term v_disc (false: v_c alone) */
    double boundary_layer; /* 1/m: width of the saturation replacing sign(s); 0 = sign (the paper) */
    int feedforward; /* add the reference's third sigma-derivative to v (off reproduces the paper) */
    double max_steering; /* rad: loss of control when the measured |phi| reaches this (the law is singular at pi/2) */
    double max_heading_error; /* rad: loss of control when |theta - theta_r| exceeds this */
    double min_w1; /* 1: loss of control when the speed in sigma-time w1 falls below this (the law divides by w1^2) */
    int remedy; /* 0 = the paper's law; 1 = switching gain scheduled in time; 2 = timing law bounded away from rest; 3 = both */
    double gain_cap; /* 1: remedy 1: bound of the gain factor rho = sigma_dot_ref / |sigma_dot| */
    double timing_blend; /* 1: remedy 2: share beta of the constant-speed law in sigma(t); sigma_dot >= beta (x_final - x_start) / (tf - t0) */
} CcControllerParams;

#endif

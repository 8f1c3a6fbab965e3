/* carcosim's equations in C: the second implementation of src/carcosim/core (plant.py, planner.py, control.py),
 * the one the native FMUs run.
 *
 * Each function is written in the same order of operations as its Python counterpart (named in its comment), so
 * that with the same libm both give the same bits: tests/test_native.py calls these functions through ctypes on
 * thousands of random states and compares them with the Python core bit for bit. Python is the reference: a
 * change to the equations is made there first, then here, and the tests say whether the two still agree.
 *
 * Pure functions on plain structs: no allocation, no global state, no I/O (messages are written into buffers the
 * caller gives). Standard C99 and libm only.
 */
#ifndef CARCOSIM_CORE_H
#define CARCOSIM_CORE_H

#include <stddef.h>

/* Inside an FMU only the fmi2* functions are exported; a test library (CARCOSIM_CORE_EXPORT) exports these too. */
#if !defined(__GNUC__) || defined(_WIN32) /* a DLL exports only what is marked dllexport: the FMI functions */
#define CC_API
#elif defined(CARCOSIM_CORE_EXPORT)
#define CC_API __attribute__((visibility("default")))
#else
#define CC_API __attribute__((visibility("hidden")))
#endif

/* ---- parameters (core/params.py): the structures generated from its declarations ------------------------------ */
#include "carcosim_params.h"

/* ---- the plant (core/plant.py) ------------------------------------------------------------------------------- */
CC_API void cc_perturbation_terms(double t, const CcPerturbation *p, double out[4]);
CC_API void cc_disturbance_terms(double t, const CcPerturbation *p, const CcActuatorDisturbance *a, double out[6]);
CC_API void cc_car_rhs_at(double x, double y, double theta, double phi, double u1, double u2, double L,
                          const double terms[6], const double ext[4], double out[4]);
CC_API double cc_saturate(double phi, double phi_max);
CC_API void cc_plant_step(double t, double h, const double q[4], const double u[2], double L,
                          const CcPerturbation *pert, int substeps, const double ext[4],
                          const CcActuatorDisturbance *act, double phi_max, double out[4]);

/* cos(theta), sin(theta) and tan(phi) of a pose's (theta, phi): what the plant's right-hand side and the control
 * law both take of it, computed once where both see the same pose */
typedef struct {
    double theta, phi, c, s, tan_phi;
} CcPoseTrig;
CC_API void cc_pose_trig(double theta, double phi, CcPoseTrig *out);

/* Values a plant step may take from its caller instead of computing them again, each used only when its
 * arguments have the same bits as the step's (so the step's bits are those of cc_plant_step): the disturbance
 * terms at terms_t (the step writes those of its end time here, the next step's start) and the trigonometry of
 * the starting pose (a controller that sampled the same pose computed it). */
typedef struct CcTermsTape CcTermsTape;
typedef struct {
    int have_terms, have_trig;
    double terms_t, terms[6];
    CcPoseTrig trig;
    CcTermsTape *tape; /* NULL, or where the step looks up and records the disturbance terms it needs */
} CcPlantMemo;

/* A tape of disturbance terms: the (time, cc_disturbance_terms at that time) a sequence of plant steps computed,
 * in the order they computed them, for one perturbation and actuator disturbance (the tape's key). Another run of
 * the same parameters over the same times (a sweep's modes share a realization's perturbation) reads each entry
 * back instead of calling libm, where the entry's time has the same bits as the time the step needs: the step's
 * bits are those of cc_plant_step. An entry whose time differs is computed and recorded in its place (the tape is
 * cut there). cc_tape_begin starts a pass: it keeps the tape when the key has the same bits, else empties it. */
struct CcTermsTape {
    CcPerturbation key_pert;
    CcActuatorDisturbance key_act;
    int keyed;
    long long cap, len, pos; /* entries: room for, recorded, the next to look at */
    long long read, computed; /* this pass: entries read back, computed (recorded or not) */
    double *t;               /* cap times */
    double *terms;           /* cap x 6 terms */
};
/* A tape of cap entries (malloc; NULL when out of memory), and its release */
CC_API CcTermsTape *cc_tape_new(long long cap);
CC_API void cc_tape_free(CcTermsTape *tape);
CC_API void cc_tape_begin(CcTermsTape *tape, const CcPerturbation *pert, const CcActuatorDisturbance *act);

/* cc_plant_step with a memo (NULL: none, cc_plant_step itself) */
CC_API void cc_plant_step_memo(double t, double h, const double q[4], const double u[2], double L,
                               const CcPerturbation *pert, int substeps, const double ext[4],
                               const CcActuatorDisturbance *act, double phi_max, CcPlantMemo *memo,
                               double out[4]);

/* ---- the planner (core/planner.py) --------------------------------------------------------------------------- */
CC_API void cc_quintic(double tau, double out[4]);
CC_API void cc_time_scaling(double t, const CcPathParams *path, double out[3]);
CC_API void cc_blended_time_scaling(double t, const CcPathParams *path, double beta, double out[3]);
CC_API double cc_peak_sigma_dot(const CcPathParams *path);
CC_API void cc_flat_output(double sigma, const CcPathParams *path, double out[4]);
CC_API void cc_curvature(double dp, double d2p, double d3p, double out[2]);
/* reference_state's theta_r and phi_r */
CC_API void cc_reference_angles(double t, const CcPathParams *path, double L, double out[2]);

/* ---- the control law (core/control.py) ------------------------------------------------------------------------ */
enum { CC_OK = 0, CC_SINGULAR = 1, CC_ZERO_DIVISION = 2 };

typedef struct { /* ControlEvaluation */
    double t, sigma, sigma_dot, u1, u2, W1, w2;
    double zeta[6], v[2], vc[2], Z[2], s[2], dZ[2];
    double x_r, y_r, theta_r, phi_r;
} CcEvaluation;

CC_API void cc_error_state(const double q[4], double w1, double dw1, double sigma, double p, double dp, double d2p,
                           double L, double out[6]);
CC_API int cc_linearizing_feedback(double theta, double phi, double w1, double dw1, double v1, double v2, double L,
                                   double out[2]);
CC_API void cc_continuous_control(const double zeta[6], double k1, double k2, double k3, double out[2]);
CC_API void cc_sliding_surface(const double zeta[6], const double Z[2], double lambda1, double lambda2,
                               double out[4]);
CC_API void cc_integral_rate(const double zeta[6], const double vc[2], double lambda1, double lambda2,
                             double out[2]);
/* the remedy bits of ControllerParams.remedy (control.py's SCHEDULED_GAIN, TIMING_LAW) */
enum { CC_SCHEDULED_GAIN = 1, CC_TIMING_LAW = 2 };
CC_API void cc_controller_time_scaling(double t, const CcControllerParams *p, double out[3]);
CC_API double cc_gain_schedule(double sigma_dot, const CcControllerParams *p);
CC_API void cc_discontinuous_control(double s1, double s2, double M1, double M2, double boundary_layer,
                                     double out[2]);
/* evaluate_control; scaling may be NULL. Returns CC_OK, CC_SINGULAR (w1 == 0) or CC_ZERO_DIVISION. */
CC_API int cc_evaluate_control(double t, const double q[4], double w1, double dw1, const double Z[2],
                               const CcControllerParams *p, int initialize, const double *scaling,
                               CcEvaluation *ev);
/* cc_evaluate_control, also handing back the trigonometry of q it computed (trig may be NULL) */
CC_API int cc_evaluate_control_trig(double t, const double q[4], double w1, double dw1, const double Z[2],
                                    const CcControllerParams *p, int initialize, const double *scaling,
                                    CcEvaluation *ev, CcPoseTrig *trig);
CC_API void cc_advance_controller_state(double w1, double dw1, const CcEvaluation *ev, double dsigma,
                                        double out[4]);
CC_API void cc_initial_controller_state(const CcControllerParams *p, double out[2]);
CC_API void cc_controller_outputs(const CcEvaluation *ev, const double q[4], double out[10]);
/* loss_of_control: 0 inside the domain, else 1 and the reason in msg */
CC_API int cc_loss_of_control(const double q[4], double w1, const CcEvaluation *ev, const CcControllerParams *p,
                              char *msg, size_t n);

/* ---- validation of whole parameter sets (the dataclasses' __post_init__) -------------------------------------- *
 * 0 when valid; else 1, with the parameter's flat name in name (as the FMUs name it) and the message of Python's
 * SlaveError in msg: "invalid parameter <name> = <value>: <InvalidParameter>". Kinds and domains of single values
 * are checked where they are set (native_model.c); these are the conditions between parameters. */
CC_API int cc_check_plant(const CcPlantParams *p, char *msg, size_t n);
CC_API int cc_check_controller(const CcControllerParams *p, char *msg, size_t n);

/* Python's repr() of a float (the shortest string that reads back as x), so that messages match the Python FMUs */
CC_API char *cc_repr(double x, char buf[32]);

#endif

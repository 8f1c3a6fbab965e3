/* carcosim's message catalogue for the native FMUs, generated from src/carcosim/core/messages.py by
 * carcosim.fmu.cparams (python -m carcosim.fmu.cparams); do not edit. Each message: its FMI log
 * category, and its printf format (every field %s, numbers as cc_repr writes them). */
#ifndef CARCOSIM_MESSAGES_H
#define CARCOSIM_MESSAGES_H

/* CC101, error: a parameter value outside its domain, or a set of values that is not valid as a whole; fields name, value, reason */
#define CC_MSG_INVALID_PARAMETER_CATEGORY "carcosim.CC101"
#define CC_MSG_INVALID_PARAMETER "invalid parameter %s = %s: %s"

/* CC201, discard: the plant refused a step: an input is NaN or infinite; fields name, value, t */
#define CC_MSG_INPUT_NOT_FINITE_CATEGORY "carcosim.CC201"
#define CC_MSG_INPUT_NOT_FINITE "input %s = %s is not finite at t = %s; step refused"

/* CC202, discard: the plant refused a step: its state would leave the finite numbers; fields t, t_end */
#define CC_MSG_STATE_NOT_FINITE_CATEGORY "carcosim.CC202"
#define CC_MSG_STATE_NOT_FINITE "the state became non-finite over [%s, %s]; step refused"

/* CC301, discard: the controller refused a step: the closed loop left the domain where the law is defined (the quantity, its value and the declared bound in the reason); fields t, reason */
#define CC_MSG_LOSS_OF_CONTROL_CATEGORY "carcosim.CC301"
#define CC_MSG_LOSS_OF_CONTROL "loss of control at t = %s: %s; step refused"

/* CC302, discard: the controller refused a step: a measured pose is NaN or infinite; fields inputs, t */
#define CC_MSG_POSE_NOT_FINITE_CATEGORY "carcosim.CC302"
#define CC_MSG_POSE_NOT_FINITE "non-finite input %s at t = %s; step refused"

/* CC303, discard: the controller refused a step: the law is singular or divides by zero there; fields t, why */
#define CC_MSG_LAW_NOT_EVALUABLE_CATEGORY "carcosim.CC303"
#define CC_MSG_LAW_NOT_EVALUABLE "the control law cannot be evaluated at t = %s: %s; step refused"

/* CC304, discard: the controller refused a step: the law's output left the finite numbers; fields t */
#define CC_MSG_OUTPUT_NOT_FINITE_CATEGORY "carcosim.CC304"
#define CC_MSG_OUTPUT_NOT_FINITE "the control law gave a non-finite output at t = %s; step refused"

#endif

/* carcosim's message catalogue for the FMUs' C parts, generated from src/carcosim/core/messages.py by
 * carcosim.fmu.cparams (python -m carcosim.fmu.cparams); do not edit. Each message: its FMI log
 * category, and its printf format (text fields %s: a model's numbers as cc_repr writes them;
 * doubles %.17g; counts %llu of an unsigned long long). */
#ifndef CARCOSIM_MESSAGES_H
#define CARCOSIM_MESSAGES_H

/* CC001, error: a call in a state where the standard forbids it; fields call, state, standard, allowed */
#define CC_MSG_NOT_ALLOWED_CATEGORY "carcosim.CC001"
#define CC_MSG_NOT_ALLOWED "%s: not allowed in state '%s' (%s allows it in: %s)"

/* CC002, error: a call to an instance that returned a fatal status; fields call, fatal, free */
#define CC_MSG_AFTER_FATAL_CATEGORY "carcosim.CC002"
#define CC_MSG_AFTER_FATAL "%s: not allowed after %s; only %s may be called"

/* CC003, error: an experiment that starts at no finite time or stops before it starts; fields call, start, stop */
#define CC_MSG_BAD_EXPERIMENT_CATEGORY "carcosim.CC003"
#define CC_MSG_BAD_EXPERIMENT "%s: startTime = %.17g, stopTime = %.17g: the start must be finite and the stop (when defined) not before it"

/* CC004, error: a get or set of values with no array; fields call, n */
#define CC_MSG_NULL_ARRAY_CATEGORY "carcosim.CC004"
#define CC_MSG_NULL_ARRAY "%s: %llu value references but a NULL array"

/* CC005, error: a value reference no variable has; fields call, vr */
#define CC_MSG_UNKNOWN_REFERENCE_CATEGORY "carcosim.CC005"
#define CC_MSG_UNKNOWN_REFERENCE "%s: no variable has the value reference %llu"

/* CC006, error: a variable got or set by a call of another type; fields call, name, vr, type, article, wanted, note */
#define CC_MSG_WRONG_TYPE_CATEGORY "carcosim.CC006"
#define CC_MSG_WRONG_TYPE "%s: %s (value reference %llu) is a %s variable, not %s %s one%s"

/* CC007, error: a variable set where the standard forbids it; fields call, name, vr, variability, causality, state, standard */
#define CC_MSG_NOT_SETTABLE_CATEGORY "carcosim.CC007"
#define CC_MSG_NOT_SETTABLE "%s: %s (value reference %llu) is a %s %s; it cannot be set in state '%s' (%s sets inputs, and parameters before initialization ends, tunable ones after)"

/* CC008, error: a step of no positive finite size; fields call, h, t */
#define CC_MSG_BAD_STEP_SIZE_CATEGORY "carcosim.CC008"
#define CC_MSG_BAD_STEP_SIZE "%s: communicationStepSize = %.17g at t = %.17g; it must be finite and > 0"

/* CC009, error: a step that does not start at the instance's time; fields call, t, time */
#define CC_MSG_STEP_NOT_FROM_HERE_CATEGORY "carcosim.CC009"
#define CC_MSG_STEP_NOT_FROM_HERE "%s: currentCommunicationPoint = %.17g, but this FMU is at t = %.17g (a step must start where the last one ended; restore an FMU state to go back)"

/* CC017, error: a step beyond the stopTime the experiment declared (FMI 2.0 and 3.0: the FMU reports an error); fields call, t_end, stop */
#define CC_MSG_PAST_STOP_CATEGORY "carcosim.CC017"
#define CC_MSG_PAST_STOP "%s: a step to t = %.17g goes past stopTime = %.17g, which the experiment declared (the FMU computes no further)"

/* CC010, error: an FMU state pointer this instance did not hand out, or freed; fields call */
#define CC_MSG_NOT_A_STATE_CATEGORY "carcosim.CC010"
#define CC_MSG_NOT_A_STATE "%s: not an FMU state of this instance (NULL, already freed, or another instance's)"

/* CC011, error: no place to write an FMU state to; fields call */
#define CC_MSG_NULL_STATE_POINTER_CATEGORY "carcosim.CC011"
#define CC_MSG_NULL_STATE_POINTER "%s: FMUstate is NULL"

/* CC012, error: a serialization buffer of another size than announced; fields call, size, size_call, expected */
#define CC_MSG_WRONG_SIZE_CATEGORY "carcosim.CC012"
#define CC_MSG_WRONG_SIZE "%s: size %llu is not the one %s gave (%llu)"

/* CC013, error: bytes that are no serialized FMU state of this FMU; fields call, size */
#define CC_MSG_NOT_SERIALIZED_CATEGORY "carcosim.CC013"
#define CC_MSG_NOT_SERIALIZED "%s: not a serialized state of this FMU (%llu bytes)"

/* CC014, error: a serialized FMU state whose time is NaN or infinite; fields call */
#define CC_MSG_NON_FINITE_TIME_CATEGORY "carcosim.CC014"
#define CC_MSG_NON_FINITE_TIME "%s: the serialized state has a non-finite time"

/* CC015, error: a call of the standard this FMU does not offer (the model description says so); fields call, why */
#define CC_MSG_NOT_SUPPORTED_CATEGORY "carcosim.CC015"
#define CC_MSG_NOT_SUPPORTED "%s: not supported (%s)"

/* CC016, error: instantiation with another FMU's GUID; fields call, token, guid */
#define CC_MSG_WRONG_GUID_CATEGORY "carcosim.CC016"
#define CC_MSG_WRONG_GUID "%s: the GUID %s is not this FMU's (%s): the model description and the binary belong to different FMUs"

/* CC101, error: a parameter value outside its domain, or a set of values that is not valid as a whole; fields name, value, reason */
#define CC_MSG_INVALID_PARAMETER_CATEGORY "carcosim.CC101"
#define CC_MSG_INVALID_PARAMETER "invalid parameter %s = %s: %s"

/* CC102, error: an FMU state (restored, or deserialized from outside) with a value outside its domain; fields name */
#define CC_MSG_INVALID_STATE_VALUE_CATEGORY "carcosim.CC102"
#define CC_MSG_INVALID_STATE_VALUE "the state holds an invalid value of %s"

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

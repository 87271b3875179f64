/*
 * fmi2_cs.c -- FMI 2.0 Co-Simulation API for the gantry-crane plant.
 *
 * Glue only: lifecycle, value access by value reference (config.h), argument
 * checking and logging. The equations live in model.c.
 *
 * Behaviour worth knowing:
 *  - Every rejected call returns fmi2Error, reports why through the logger
 *    (category "logStatusError", always, whatever fmi2SetDebugLogging says) and
 *    leaves the instance exactly as it was, so a lenient master may go on.
 *  - fmi2SetReal/fmi2SetInteger check all values first and then set all of
 *    them, or none.
 *  - fmi2DoStep(h) takes ceil(h / h_max) equal RK4 substeps, inputs held
 *    (model.c). The FMU keeps its own time (sum of the h); it does not check
 *    currentCommunicationPoint against it.
 *  - Getting/setting/serialising the FMU state, directional derivatives, input
 *    interpolation, output derivatives and Model Exchange are not supported
 *    (declared so in modelDescription.xml); those functions return fmi2Error.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"

#include "config.h"
#include "model.h"
#include "variables.h"

/* ------------------------------------------------------------------------ */
/* Instance                                                                  */

/* FMI 2.0 Co-Simulation states (spec. section 4.2.4), as far as we need them. */
typedef enum {
    MODE_INSTANTIATED,    /* after fmi2Instantiate / fmi2Reset */
    MODE_INITIALIZATION,  /* between Enter- and ExitInitializationMode */
    MODE_STEP_COMPLETE,   /* slaveInitialized: fmi2DoStep allowed */
    MODE_TERMINATED
} Mode;

typedef struct {
    char *instance_name;
    fmi2CallbackLogger logger;
    fmi2CallbackFreeMemory free_memory;
    fmi2ComponentEnvironment environment;
    int log_events;        /* category "logEvents" enabled */
    Mode mode;
    double time_s;         /* time of the last communication point [s] */
    CraneParams params;
    CraneInputs inputs;
    CraneState start;      /* x0, phi0, x_dot0, phi_dot0 */
    CraneState state;      /* valid from fmi2ExitInitializationMode on */
} Instance;

static void set_defaults(Instance *inst)
{
    crane_default_params(&inst->params);
    crane_default_inputs(&inst->inputs);
    crane_default_state(&inst->start);
    inst->state = inst->start;
    inst->time_s = 0.0;
    inst->mode = MODE_INSTANTIATED;
}

/* ------------------------------------------------------------------------ */
/* Logging                                                                   */

static void vlog(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *name,
                 fmi2Status status, const char *category, const char *fmt, va_list ap)
{
    char text[512];
    char escaped[1024];
    size_t i, j = 0;

    if (!logger) return;
    vsnprintf(text, sizeof text, fmt, ap);
    /* The logger treats the message as a printf format: escape '%'. */
    for (i = 0; text[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    logger(env, name ? name : MODEL_IDENTIFIER, status, category, escaped);
}

__attribute__((format(printf, 2, 3)))
static fmi2Status fail(const Instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst->logger, inst->environment, inst->instance_name, fmi2Error, "logStatusError", fmt, ap);
    va_end(ap);
    return fmi2Error;
}

__attribute__((format(printf, 2, 3)))
static void log_event(const Instance *inst, const char *fmt, ...)
{
    va_list ap;
    if (!inst->log_events) return;
    va_start(ap, fmt);
    vlog(inst->logger, inst->environment, inst->instance_name, fmi2OK, "logEvents", fmt, ap);
    va_end(ap);
}

static const char *mode_name(Mode mode)
{
    switch (mode) {
    case MODE_INSTANTIATED: return "instantiated";
    case MODE_INITIALIZATION: return "initialization mode";
    case MODE_STEP_COMPLETE: return "step mode (initialized)";
    case MODE_TERMINATED: return "terminated";
    }
    return "unknown";
}

static fmi2Status wrong_mode(const Instance *inst, const char *function)
{
    return fail(inst, "%s: not allowed when the instance is %s.", function, mode_name(inst->mode));
}

static fmi2Status unsupported(fmi2Component c, const char *function, const char *what)
{
    if (!c) return fmi2Error;
    return fail((const Instance *)c, "%s: %s is not supported by this FMU.", function, what);
}

/* ------------------------------------------------------------------------ */
/* Value access                                                              */

/* Address of a Real parameter or input; NULL for outputs and non-Reals. */
static double *real_slot(Instance *inst, fmi2ValueReference vr)
{
    switch ((ValueReference)vr) {
    case vr_M: return &inst->params.M_kg;
    case vr_l: return &inst->params.l_m;
    case vr_g0: return &inst->params.g0_m_s2;
    case vr_B_x: return &inst->params.B_x_N_s_m;
    case vr_B_phi: return &inst->params.B_phi_N_m_s_rad;
    case vr_P_x: return &inst->params.P_x_N;
    case vr_P_phi: return &inst->params.P_phi_N_m;
    case vr_v_eps: return &inst->params.v_eps;
    case vr_h_max: return &inst->params.h_max_s;
    case vr_x0: return &inst->start.v[CRANE_X];
    case vr_phi0: return &inst->start.v[CRANE_PHI];
    case vr_x_dot0: return &inst->start.v[CRANE_X_DOT];
    case vr_phi_dot0: return &inst->start.v[CRANE_PHI_DOT];
    case vr_force: return &inst->inputs.force_N;
    case vr_eta_x: return &inst->inputs.eta_x_N;
    case vr_eta_phi: return &inst->inputs.eta_phi_N_m;
    case vr_payload_mass: return &inst->inputs.payload_mass_kg;
    default: return NULL;
    }
}

/* Output vr -> state index; before initialisation outputs show the start values. */
static double output_value(const Instance *inst, fmi2ValueReference vr)
{
    const CraneState *s = (inst->mode == MODE_STEP_COMPLETE || inst->mode == MODE_TERMINATED)
                              ? &inst->state : &inst->start;
    switch ((ValueReference)vr) {
    case vr_x: return s->v[CRANE_X];
    case vr_phi: return s->v[CRANE_PHI];
    case vr_x_dot: return s->v[CRANE_X_DOT];
    default: return s->v[CRANE_PHI_DOT];
    }
}

/* Can variable vr of type `type` be set now? Logs and returns fmi2Error if not. */
static fmi2Status check_settable(const Instance *inst, const char *function,
                                 fmi2ValueReference vr, VarType type)
{
    if (vr >= (fmi2ValueReference)vr_count || VARS[vr].type != type) {
        return fail(inst, "%s: unknown value reference %u; nothing was set.", function, (unsigned)vr);
    }
    switch (VARS[vr].kind) {
    case KIND_OUTPUT:
        return fail(inst, "%s: %s is an output and cannot be set; nothing was set.", function, VARS[vr].name);
    case KIND_PARAMETER:
        if (inst->mode != MODE_INSTANTIATED && inst->mode != MODE_INITIALIZATION) {
            return fail(inst, "%s: %s is a fixed parameter and cannot be set when the instance is %s; "
                        "nothing was set.", function, VARS[vr].name, mode_name(inst->mode));
        }
        return fmi2OK;
    case KIND_INPUT:
        if (inst->mode == MODE_TERMINATED) {
            return fail(inst, "%s: %s cannot be set when the instance is %s; nothing was set.",
                        function, VARS[vr].name, mode_name(inst->mode));
        }
        return fmi2OK;
    }
    return fmi2Error;
}

static fmi2Status check_real_value(const Instance *inst, fmi2ValueReference vr, double value)
{
    const VarInfo *v = &VARS[vr];
    if (!isfinite(value)) {
        return fail(inst, "fmi2SetReal: %s = %g [%s] is not finite; nothing was set.", v->name, value, v->unit);
    }
    if (v->domain == DOMAIN_POSITIVE && !(value > 0.0)) {
        return fail(inst, "fmi2SetReal: %s = %g [%s] is out of range, must be > 0; nothing was set.",
                    v->name, value, v->unit);
    }
    if (v->domain == DOMAIN_NONNEGATIVE && !(value >= 0.0)) {
        return fail(inst, "fmi2SetReal: %s = %g [%s] is out of range, must be >= 0; nothing was set.",
                    v->name, value, v->unit);
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------------ */
/* Common functions                                                          */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Instance *inst = (Instance *)c;
    int log_events = inst ? inst->log_events : 0;
    size_t i;

    if (!inst) return fmi2Error;
    if (nCategories == 0) {
        inst->log_events = loggingOn ? 1 : 0;
        return fmi2OK;
    }
    if (!categories) return fail(inst, "fmi2SetDebugLogging: categories is NULL.");
    for (i = 0; i < nCategories; i++) {
        if (categories[i] && strcmp(categories[i], "logEvents") == 0) {
            log_events = loggingOn ? 1 : 0;
        } else if (categories[i] && strcmp(categories[i], "logStatusError") == 0) {
            /* errors are always reported */
        } else {
            return fail(inst, "fmi2SetDebugLogging: unknown log category \"%s\" "
                        "(known: logEvents, logStatusError).", categories[i] ? categories[i] : "(null)");
        }
    }
    inst->log_events = log_events;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance proto; /* for logging before the instance exists */
    Instance *inst;
    size_t name_len;

    (void)fmuResourceLocation; /* the plant needs no resources */
    (void)visible;

    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;

    memset(&proto, 0, sizeof proto);
    proto.logger = functions->logger;
    proto.environment = functions->componentEnvironment;
    proto.instance_name = (char *)(instanceName ? instanceName : MODEL_IDENTIFIER);

    if (!instanceName || instanceName[0] == '\0') {
        fail(&proto, "fmi2Instantiate: instanceName must be a non-empty string.");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        fail(&proto, "fmi2Instantiate: this FMU supports Co-Simulation only (fmuType = %d).", (int)fmuType);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        fail(&proto, "fmi2Instantiate: GUID \"%s\" does not match the expected \"%s\".",
             fmuGUID ? fmuGUID : "(null)", INSTANTIATION_TOKEN);
        return NULL;
    }

    inst = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    name_len = strlen(instanceName);
    if (inst) inst->instance_name = (char *)functions->allocateMemory(name_len + 1, 1);
    if (!inst || !inst->instance_name) {
        if (inst) functions->freeMemory(inst);
        fail(&proto, "fmi2Instantiate: out of memory.");
        return NULL;
    }
    memcpy(inst->instance_name, instanceName, name_len + 1);
    inst->logger = functions->logger;
    inst->free_memory = functions->freeMemory;
    inst->environment = functions->componentEnvironment;
    inst->log_events = loggingOn ? 1 : 0;
    set_defaults(inst);
    log_event(inst, "fmi2Instantiate: instance \"%s\" created.", inst->instance_name);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    fmi2CallbackFreeMemory free_memory;

    if (!inst) return;
    free_memory = inst->free_memory;
    free_memory(inst->instance_name);
    free_memory(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *inst = (Instance *)c;

    (void)toleranceDefined; /* fixed-step RK4: accuracy is set by h_max */
    (void)tolerance; (void)stopTimeDefined; (void)stopTime;

    if (!inst) return fmi2Error;
    if (inst->mode != MODE_INSTANTIATED) return wrong_mode(inst, "fmi2SetupExperiment");
    if (!isfinite(startTime)) return fail(inst, "fmi2SetupExperiment: startTime = %g [s] is not finite.", startTime);
    inst->time_s = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;

    if (!inst) return fmi2Error;
    if (inst->mode != MODE_INSTANTIATED) return wrong_mode(inst, "fmi2EnterInitializationMode");
    inst->mode = MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;

    if (!inst) return fmi2Error;
    if (inst->mode != MODE_INITIALIZATION) return wrong_mode(inst, "fmi2ExitInitializationMode");
    inst->state = inst->start;
    inst->mode = MODE_STEP_COMPLETE;
    log_event(inst, "fmi2ExitInitializationMode: t = %g s, (x, phi, x_dot, phi_dot) = (%g, %g, %g, %g).",
              inst->time_s, inst->state.v[CRANE_X], inst->state.v[CRANE_PHI],
              inst->state.v[CRANE_X_DOT], inst->state.v[CRANE_PHI_DOT]);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = (Instance *)c;

    if (!inst) return fmi2Error;
    if (inst->mode != MODE_STEP_COMPLETE) return wrong_mode(inst, "fmi2Terminate");
    inst->mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = (Instance *)c;

    if (!inst) return fmi2Error;
    set_defaults(inst);
    log_event(inst, "fmi2Reset: defaults restored.");
    return fmi2OK;
}

/* ------------------------------------------------------------------------ */
/* Getting and setting values                                                */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t i;

    if (!inst) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fail(inst, "fmi2GetReal: vr or value is NULL.");
    for (i = 0; i < nvr; i++) {
        const fmi2ValueReference r = vr[i];
        const double *slot;
        if (r >= (fmi2ValueReference)vr_count || VARS[r].type != TYPE_REAL) {
            return fail(inst, "fmi2GetReal: unknown value reference %u.", (unsigned)r);
        }
        if (VARS[r].kind == KIND_OUTPUT) {
            value[i] = output_value(inst, r);
        } else {
            slot = real_slot(inst, r);
            value[i] = *slot;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    size_t i;

    if (!inst) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fail(inst, "fmi2GetInteger: vr or value is NULL.");
    for (i = 0; i < nvr; i++) {
        if (vr[i] != (fmi2ValueReference)vr_coriolis_form) {
            return fail(inst, "fmi2GetInteger: unknown value reference %u.", (unsigned)vr[i]);
        }
        value[i] = (fmi2Integer)inst->params.coriolis_form;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    (void)value;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail((Instance *)c, "fmi2GetBoolean: unknown value reference %u (no Boolean variables).",
                vr ? (unsigned)vr[0] : 0u);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    (void)value;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail((Instance *)c, "fmi2GetString: unknown value reference %u (no String variables).",
                vr ? (unsigned)vr[0] : 0u);
}

/* Hot path (four inputs per bench cycle): one pass to check, one to store. */
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t i;

    if (!inst) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fail(inst, "fmi2SetReal: vr or value is NULL.");
    for (i = 0; i < nvr; i++) {
        if (check_settable(inst, "fmi2SetReal", vr[i], TYPE_REAL) != fmi2OK) return fmi2Error;
        if (check_real_value(inst, vr[i], value[i]) != fmi2OK) return fmi2Error;
    }
    for (i = 0; i < nvr; i++) *real_slot(inst, vr[i]) = value[i];
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    size_t i;

    if (!inst) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fail(inst, "fmi2SetInteger: vr or value is NULL.");
    for (i = 0; i < nvr; i++) {
        if (check_settable(inst, "fmi2SetInteger", vr[i], TYPE_INTEGER) != fmi2OK) return fmi2Error;
        if (value[i] != CRANE_CORIOLIS_LAGRANGE && value[i] != CRANE_CORIOLIS_PRINTED) {
            return fail(inst, "fmi2SetInteger: coriolis_form = %d is out of range, must be 0 (Lagrangian) "
                        "or 1 (as printed in eq. (25)); nothing was set.", (int)value[i]);
        }
    }
    for (i = 0; i < nvr; i++) inst->params.coriolis_form = (CraneCoriolisForm)value[i];
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    (void)value;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail((Instance *)c, "fmi2SetBoolean: unknown value reference %u (no Boolean variables).",
                vr ? (unsigned)vr[0] : 0u);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    (void)value;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return fail((Instance *)c, "fmi2SetString: unknown value reference %u (no String variables).",
                vr ? (unsigned)vr[0] : 0u);
}

/* ------------------------------------------------------------------------ */
/* FMU state and directional derivatives: not supported                      */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)FMUstate;
    return unsupported(c, "fmi2GetFMUstate", "getting the FMU state (canGetAndSetFMUstate=\"false\")");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    (void)FMUstate;
    return unsupported(c, "fmi2SetFMUstate", "setting the FMU state (canGetAndSetFMUstate=\"false\")");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    /* FMI 2.0: a NULL state is ignored. We never hand out any other. */
    if (!FMUstate || !*FMUstate) return c ? fmi2OK : fmi2Error;
    return unsupported(c, "fmi2FreeFMUstate", "the FMU state (canGetAndSetFMUstate=\"false\")");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)FMUstate; (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize", "serialising the FMU state (canSerializeFMUstate=\"false\")");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    (void)FMUstate; (void)serializedState; (void)size;
    return unsupported(c, "fmi2SerializeFMUstate", "serialising the FMU state (canSerializeFMUstate=\"false\")");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    (void)serializedState; (void)size; (void)FMUstate;
    return unsupported(c, "fmi2DeSerializeFMUstate", "serialising the FMU state (canSerializeFMUstate=\"false\")");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative",
                       "computing directional derivatives (providesDirectionalDerivative=\"false\")");
}

/* ------------------------------------------------------------------------ */
/* Model Exchange: not supported (fmi2Instantiate refuses fmi2ModelExchange), */
/* exported because the header declares them and some masters look them up. */

#define ME_ONLY "Model Exchange"

fmi2Status fmi2EnterEventMode(fmi2Component c) { return unsupported(c, "fmi2EnterEventMode", ME_ONLY); }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *fmi2eventInfo)
{
    (void)fmi2eventInfo;
    return unsupported(c, "fmi2NewDiscreteStates", ME_ONLY);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    return unsupported(c, "fmi2EnterContinuousTimeMode", ME_ONLY);
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(c, "fmi2CompletedIntegratorStep", ME_ONLY);
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    (void)time;
    return unsupported(c, "fmi2SetTime", ME_ONLY);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    (void)x; (void)nx;
    return unsupported(c, "fmi2SetContinuousStates", ME_ONLY);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    (void)derivatives; (void)nx;
    return unsupported(c, "fmi2GetDerivatives", ME_ONLY);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    (void)eventIndicators; (void)ni;
    return unsupported(c, "fmi2GetEventIndicators", ME_ONLY);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    (void)x; (void)nx;
    return unsupported(c, "fmi2GetContinuousStates", ME_ONLY);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    (void)x_nominal; (void)nx;
    return unsupported(c, "fmi2GetNominalsOfContinuousStates", ME_ONLY);
}

/* ------------------------------------------------------------------------ */
/* Co-Simulation                                                             */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives", "input interpolation (canInterpolateInputs=\"false\")");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives", "output derivatives (maxOutputDerivativeOrder=\"0\")");
}

/* Hot path: advance by h [s] with inputs held; no allocation (model.c works on
   a stack copy and commits it only if it stayed finite). */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *inst = (Instance *)c;
    const double h_s = communicationStepSize;

    (void)currentCommunicationPoint; /* the FMU keeps its own time, see top of file */
    (void)noSetFMUStatePriorToCurrentPoint;

    if (!inst) return fmi2Error;
    if (inst->mode != MODE_STEP_COMPLETE) return wrong_mode(inst, "fmi2DoStep");
    if (!(h_s > 0.0) || !isfinite(h_s)) {
        return fail(inst, "fmi2DoStep: communicationStepSize = %g [s] must be finite and > 0.", h_s);
    }

    switch (crane_advance(&inst->params, &inst->inputs, &inst->state, h_s)) {
    case CRANE_OK:
        inst->time_s += h_s;
        return fmi2OK;
    case CRANE_TOO_MANY_SUBSTEPS:
        return fail(inst, "fmi2DoStep: communicationStepSize = %g s needs more than %ld substeps of "
                    "h_max = %g s; state kept.", h_s, CRANE_MAX_SUBSTEPS, inst->params.h_max_s);
    case CRANE_NONFINITE:
        break;
    }
    return fail(inst, "fmi2DoStep: the state became non-finite in the step from t = %g s with h = %g s "
                "(force = %g N, eta_x = %g N, eta_phi = %g N.m, payload_mass = %g kg); state kept at "
                "(x, phi, x_dot, phi_dot) = (%g, %g, %g, %g).", inst->time_s, h_s, inst->inputs.force_N,
                inst->inputs.eta_x_N, inst->inputs.eta_phi_N_m, inst->inputs.payload_mass_kg,
                inst->state.v[CRANE_X], inst->state.v[CRANE_PHI], inst->state.v[CRANE_X_DOT],
                inst->state.v[CRANE_PHI_DOT]);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return unsupported(c, "fmi2CancelStep", "cancelling a step (fmi2DoStep never returns fmi2Pending)");
}

/* Status inquiry (spec. section 4.2.3): fmi2Discard where the information does not apply. */

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s; (void)value;
    return c ? fmi2Discard : fmi2Error; /* no asynchronous steps, nothing is ever pending */
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = (Instance *)c;

    if (!inst) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    if (!value) return fail(inst, "fmi2GetRealStatus: value is NULL.");
    *value = inst->time_s;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s; (void)value;
    return c ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *inst = (Instance *)c;

    if (!inst) return fmi2Error;
    if (s != fmi2Terminated) return fmi2Discard;
    if (!value) return fail(inst, "fmi2GetBooleanStatus: value is NULL.");
    *value = fmi2False; /* the plant never asks to stop */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s; (void)value;
    return c ? fmi2Discard : fmi2Error;
}

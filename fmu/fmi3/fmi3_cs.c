/*
 * fmi3_cs.c -- FMI 3.0 Co-Simulation API for the gantry-crane plant.
 *
 * Glue only, beside the FMI 2.0 glue (fmi2_cs.c): the same equations (model.c), the same
 * variables and checks (variables.h, config.h), so both FMUs compute the same trajectories
 * bit for bit. What differs is the standard's interface:
 *  - fmi3InstantiateCoSimulation with a log callback and no memory callbacks (calloc/free);
 *  - typed access (fmi3GetFloat64/fmi3SetFloat64 for the Reals, Int32 for coriolis_form)
 *    and the independent variable time (VR_TIME, read-only);
 *  - fmi3EnterInitializationMode takes the start time; fmi3DoStep reports no event, no
 *    early return and the time it reached.
 * Every rejected call returns fmi3Error, says why in category "logStatusError" and leaves
 * the instance as it was. Event mode, the FMU state, derivatives, clocks, Model Exchange and
 * Scheduled Execution are not supported (declared so in modelDescription.xml).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#include "config.h"
#include "model.h"
#include "variables.h"

/* FMI 3.0 Co-Simulation states (spec. section 4.3), as far as we need them. */
typedef enum {
    MODE_INSTANTIATED,    /* after fmi3InstantiateCoSimulation / fmi3Reset */
    MODE_INITIALIZATION,  /* between Enter- and ExitInitializationMode */
    MODE_STEP,            /* Step Mode: fmi3DoStep allowed */
    MODE_TERMINATED
} Mode;

typedef struct {
    char *instance_name;
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment environment;
    int log_events;        /* category "logEvents" enabled */
    Mode mode;
    double time_s;         /* time of the last communication point [s] */
    CraneParams params;
    CraneInputs inputs;
    CraneState start;      /* x0, phi0, x_dot0, phi_dot0 */
    CraneState state;      /* valid from fmi3ExitInitializationMode on */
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

static void vlog(const Instance *inst, fmi3Status status, const char *category,
                 const char *fmt, va_list ap)
{
    char text[512];

    if (!inst->logger) return;
    vsnprintf(text, sizeof text, fmt, ap); /* FMI 3.0 passes the message as it is */
    inst->logger(inst->environment, status, category, text);
}

__attribute__((format(printf, 2, 3)))
static fmi3Status fail(const Instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(inst, fmi3Error, "logStatusError", fmt, ap);
    va_end(ap);
    return fmi3Error;
}

__attribute__((format(printf, 2, 3)))
static void log_event(const Instance *inst, const char *fmt, ...)
{
    va_list ap;
    if (!inst->log_events) return;
    va_start(ap, fmt);
    vlog(inst, fmi3OK, "logEvents", fmt, ap);
    va_end(ap);
}

static const char *mode_name(Mode mode)
{
    switch (mode) {
    case MODE_INSTANTIATED: return "instantiated";
    case MODE_INITIALIZATION: return "initialization mode";
    case MODE_STEP: return "step mode";
    case MODE_TERMINATED: return "terminated";
    }
    return "unknown";
}

static fmi3Status wrong_mode(const Instance *inst, const char *function)
{
    return fail(inst, "%s: not allowed when the instance is %s.", function, mode_name(inst->mode));
}

static fmi3Status unsupported(fmi3Instance instance, const char *function)
{
    if (!instance) return fmi3Error;
    return fail((const Instance *)instance, "%s: not supported by this FMU (co-simulation without "
                "event mode, FMU state, derivatives or clocks).", function);
}

/* Get/Set of a type the FMU has no variable of: nothing to do for no value reference. */
static fmi3Status no_variables(fmi3Instance instance, const char *function, size_t n,
                               const fmi3ValueReference vr[])
{
    if (!instance) return fmi3Error;
    if (n == 0) return fmi3OK;
    return fail((const Instance *)instance, "%s: unknown value reference %u (no variable of "
                "this type).", function, vr ? (unsigned)vr[0] : 0u);
}

/* ------------------------------------------------------------------------ */
/* Value access                                                              */

/* Address of a Real parameter or input; NULL for outputs and non-Reals. */
static double *real_slot(Instance *inst, fmi3ValueReference vr)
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
static double output_value(const Instance *inst, fmi3ValueReference vr)
{
    const CraneState *s = (inst->mode == MODE_STEP || inst->mode == MODE_TERMINATED)
                              ? &inst->state : &inst->start;
    switch ((ValueReference)vr) {
    case vr_x: return s->v[CRANE_X];
    case vr_phi: return s->v[CRANE_PHI];
    case vr_x_dot: return s->v[CRANE_X_DOT];
    default: return s->v[CRANE_PHI_DOT];
    }
}

static fmi3Status check_settable(const Instance *inst, const char *function,
                                 fmi3ValueReference vr, VarType type)
{
    if (vr == VR_TIME) {
        return fail(inst, "%s: time is the independent variable and cannot be set; nothing was set.",
                    function);
    }
    if (vr >= (fmi3ValueReference)vr_count || VARS[vr].type != type) {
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
        return fmi3OK;
    case KIND_INPUT:
        if (inst->mode == MODE_TERMINATED) {
            return fail(inst, "%s: %s cannot be set when the instance is %s; nothing was set.",
                        function, VARS[vr].name, mode_name(inst->mode));
        }
        return fmi3OK;
    }
    return fmi3Error;
}

static fmi3Status check_real_value(const Instance *inst, fmi3ValueReference vr, double value)
{
    const VarInfo *v = &VARS[vr];
    if (!isfinite(value)) {
        return fail(inst, "fmi3SetFloat64: %s = %g [%s] is not finite; nothing was set.", v->name, value, v->unit);
    }
    if (v->domain == DOMAIN_POSITIVE && !(value > 0.0)) {
        return fail(inst, "fmi3SetFloat64: %s = %g [%s] is out of range, must be > 0; nothing was set.",
                    v->name, value, v->unit);
    }
    if (v->domain == DOMAIN_NONNEGATIVE && !(value >= 0.0)) {
        return fail(inst, "fmi3SetFloat64: %s = %g [%s] is out of range, must be >= 0; nothing was set.",
                    v->name, value, v->unit);
    }
    return fmi3OK;
}

/* One value per scalar variable: nValues must equal nValueReferences. */
static fmi3Status check_arrays(const Instance *inst, const char *function, const void *vr,
                               size_t nvr, const void *values, size_t nvalues)
{
    if (nvr > 0 && (!vr || !values)) return fail(inst, "%s: valueReferences or values is NULL.", function);
    if (nvalues != nvr) {
        return fail(inst, "%s: nValues = %zu, must equal nValueReferences = %zu (scalar variables).",
                    function, nvalues, nvr);
    }
    return fmi3OK;
}

/* ------------------------------------------------------------------------ */
/* Inquire version, logging                                                  */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    Instance *inst = (Instance *)instance;
    int log_events = inst ? inst->log_events : 0;
    size_t i;

    if (!inst) return fmi3Error;
    if (nCategories == 0) {
        inst->log_events = loggingOn ? 1 : 0;
        return fmi3OK;
    }
    if (!categories) return fail(inst, "fmi3SetDebugLogging: categories is NULL.");
    for (i = 0; i < nCategories; i++) {
        if (categories[i] && strcmp(categories[i], "logEvents") == 0) {
            log_events = loggingOn ? 1 : 0;
        } else if (categories[i] && strcmp(categories[i], "logStatusError") == 0) {
            /* errors are always reported */
        } else {
            return fail(inst, "fmi3SetDebugLogging: unknown log category \"%s\" "
                        "(known: logEvents, logStatusError).", categories[i] ? categories[i] : "(null)");
        }
    }
    inst->log_events = log_events;
    return fmi3OK;
}

/* ------------------------------------------------------------------------ */
/* Creation and destruction                                                  */

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)instanceEnvironment; (void)logMessage;
    return NULL; /* Co-Simulation only */
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Instance proto; /* for logging before the instance exists */
    Instance *inst;
    size_t name_len;

    (void)resourcePath; /* the plant needs no resources */
    (void)visible; (void)earlyReturnAllowed; /* it never returns early */
    (void)requiredIntermediateVariables; (void)intermediateUpdate;

    memset(&proto, 0, sizeof proto);
    proto.logger = logMessage;
    proto.environment = instanceEnvironment;
    if (!instanceName || instanceName[0] == '\0') {
        fail(&proto, "fmi3InstantiateCoSimulation: instanceName must be a non-empty string.");
        return NULL;
    }
    if (!instantiationToken || strcmp(instantiationToken, INSTANTIATION_TOKEN) != 0) {
        fail(&proto, "fmi3InstantiateCoSimulation: instantiationToken \"%s\" does not match the "
             "expected \"%s\".", instantiationToken ? instantiationToken : "(null)", INSTANTIATION_TOKEN);
        return NULL;
    }
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        fail(&proto, "fmi3InstantiateCoSimulation: this FMU has no event mode and no intermediate "
             "update (hasEventMode=\"false\", providesIntermediateUpdate=\"false\").");
        return NULL;
    }
    inst = (Instance *)calloc(1, sizeof(Instance));
    name_len = strlen(instanceName);
    if (inst) inst->instance_name = (char *)malloc(name_len + 1);
    if (!inst || !inst->instance_name) {
        free(inst);
        fail(&proto, "fmi3InstantiateCoSimulation: out of memory.");
        return NULL;
    }
    memcpy(inst->instance_name, instanceName, name_len + 1);
    inst->logger = logMessage;
    inst->environment = instanceEnvironment;
    inst->log_events = loggingOn ? 1 : 0;
    set_defaults(inst);
    log_event(inst, "fmi3InstantiateCoSimulation: instance \"%s\" created.", inst->instance_name);
    return inst;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName,
                                               fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)instanceEnvironment; (void)logMessage; (void)clockUpdate;
    (void)lockPreemption; (void)unlockPreemption;
    return NULL; /* Co-Simulation only */
}

void fmi3FreeInstance(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;

    if (!inst) return;
    free(inst->instance_name);
    free(inst);
}

/* ------------------------------------------------------------------------ */
/* Initialization, termination, reset                                        */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    Instance *inst = (Instance *)instance;

    (void)toleranceDefined; /* fixed-step RK4: accuracy is set by h_max */
    (void)tolerance; (void)stopTimeDefined; (void)stopTime;

    if (!inst) return fmi3Error;
    if (inst->mode != MODE_INSTANTIATED) return wrong_mode(inst, "fmi3EnterInitializationMode");
    if (!isfinite(startTime)) {
        return fail(inst, "fmi3EnterInitializationMode: startTime = %g [s] is not finite.", startTime);
    }
    inst->time_s = startTime;
    inst->mode = MODE_INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;

    if (!inst) return fmi3Error;
    if (inst->mode != MODE_INITIALIZATION) return wrong_mode(inst, "fmi3ExitInitializationMode");
    inst->state = inst->start;
    inst->mode = MODE_STEP; /* no event mode: straight to Step Mode */
    log_event(inst, "fmi3ExitInitializationMode: t = %g s, (x, phi, x_dot, phi_dot) = (%g, %g, %g, %g).",
              inst->time_s, inst->state.v[CRANE_X], inst->state.v[CRANE_PHI],
              inst->state.v[CRANE_X_DOT], inst->state.v[CRANE_PHI_DOT]);
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;

    if (!inst) return fmi3Error;
    if (inst->mode != MODE_STEP) return wrong_mode(inst, "fmi3Terminate");
    inst->mode = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;

    if (!inst) return fmi3Error;
    set_defaults(inst);
    log_event(inst, "fmi3Reset: defaults restored.");
    return fmi3OK;
}

/* ------------------------------------------------------------------------ */
/* Getting and setting values                                                */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i;

    if (!inst) return fmi3Error;
    if (check_arrays(inst, "fmi3GetFloat64", valueReferences, nValueReferences, values,
                     nValues) != fmi3OK) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) {
        const fmi3ValueReference r = valueReferences[i];
        if (r == VR_TIME) {
            values[i] = inst->time_s;
        } else if (r >= (fmi3ValueReference)vr_count || VARS[r].type != TYPE_REAL) {
            return fail(inst, "fmi3GetFloat64: unknown value reference %u.", (unsigned)r);
        } else if (VARS[r].kind == KIND_OUTPUT) {
            values[i] = output_value(inst, r);
        } else {
            values[i] = *real_slot(inst, r);
        }
    }
    return fmi3OK;
}

/* Hot path (four inputs per bench cycle): one pass to check, one to store. */
fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i;

    if (!inst) return fmi3Error;
    if (check_arrays(inst, "fmi3SetFloat64", valueReferences, nValueReferences, values,
                     nValues) != fmi3OK) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) {
        if (check_settable(inst, "fmi3SetFloat64", valueReferences[i], TYPE_REAL) != fmi3OK) return fmi3Error;
        if (check_real_value(inst, valueReferences[i], values[i]) != fmi3OK) return fmi3Error;
    }
    for (i = 0; i < nValueReferences; i++) *real_slot(inst, valueReferences[i]) = values[i];
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i;

    if (!inst) return fmi3Error;
    if (check_arrays(inst, "fmi3GetInt32", valueReferences, nValueReferences, values,
                     nValues) != fmi3OK) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) {
        if (valueReferences[i] != (fmi3ValueReference)vr_coriolis_form) {
            return fail(inst, "fmi3GetInt32: unknown value reference %u.", (unsigned)valueReferences[i]);
        }
        values[i] = (fmi3Int32)inst->params.coriolis_form;
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i;

    if (!inst) return fmi3Error;
    if (check_arrays(inst, "fmi3SetInt32", valueReferences, nValueReferences, values,
                     nValues) != fmi3OK) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) {
        if (check_settable(inst, "fmi3SetInt32", valueReferences[i], TYPE_INTEGER) != fmi3OK) return fmi3Error;
        if (values[i] != CRANE_CORIOLIS_LAGRANGE && values[i] != CRANE_CORIOLIS_PRINTED) {
            return fail(inst, "fmi3SetInt32: coriolis_form = %d is out of range, must be 0 (Lagrangian) "
                        "or 1 (as printed in eq. (25)); nothing was set.", (int)values[i]);
        }
    }
    for (i = 0; i < nValueReferences; i++) inst->params.coriolis_form = (CraneCoriolisForm)values[i];
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    /* A NULL state is ignored. We never hand out any other. */
    if (!FMUState || !*FMUState) return instance ? fmi3OK : fmi3Error;
    return unsupported(instance, "fmi3FreeFMUState");
}

/* ------------------------------------------------------------------------ */
/* Co-Simulation                                                             */

/* Hot path: advance by h [s] with inputs held; no allocation (model.c works on
   a stack copy and commits it only if it stayed finite). */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    Instance *inst = (Instance *)instance;
    const double h_s = communicationStepSize;

    (void)currentCommunicationPoint; /* the FMU keeps its own time, as fmi2_cs.c */
    (void)noSetFMUStatePriorToCurrentPoint;

    if (!inst) return fmi3Error;
    if (inst->mode != MODE_STEP) return wrong_mode(inst, "fmi3DoStep");
    if (!(h_s > 0.0) || !isfinite(h_s)) {
        return fail(inst, "fmi3DoStep: communicationStepSize = %g [s] must be finite and > 0.", h_s);
    }
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    switch (crane_advance(&inst->params, &inst->inputs, &inst->state, h_s)) {
    case CRANE_OK:
        inst->time_s += h_s;
        if (lastSuccessfulTime) *lastSuccessfulTime = inst->time_s;
        return fmi3OK;
    case CRANE_TOO_MANY_SUBSTEPS:
        if (lastSuccessfulTime) *lastSuccessfulTime = inst->time_s;
        return fail(inst, "fmi3DoStep: communicationStepSize = %g s needs more than %ld substeps of "
                    "h_max = %g s; state kept.", h_s, CRANE_MAX_SUBSTEPS, inst->params.h_max_s);
    case CRANE_NONFINITE:
        break;
    }
    if (lastSuccessfulTime) *lastSuccessfulTime = inst->time_s;
    return fail(inst, "fmi3DoStep: the state became non-finite in the step from t = %g s with h = %g s "
                "(force = %g N, eta_x = %g N, eta_phi = %g N.m, payload_mass = %g kg); state kept at "
                "(x, phi, x_dot, phi_dot) = (%g, %g, %g, %g).", inst->time_s, h_s, inst->inputs.force_N,
                inst->inputs.eta_x_N, inst->inputs.eta_phi_N_m, inst->inputs.payload_mass_kg,
                inst->state.v[CRANE_X], inst->state.v[CRANE_PHI], inst->state.v[CRANE_X_DOT],
                inst->state.v[CRANE_PHI_DOT]);
}

/* ------------------------------------------------------------------------ */
/* Not supported: the rest of the FMI 3.0 API, exported because the header    */
/* declares it and masters look it up.                                       */

fmi3Status fmi3EnterEventMode(
    fmi3Instance instance)
{

    return unsupported(instance, "fmi3EnterEventMode");
}

fmi3Status fmi3GetFloat32(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3Float32 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetFloat32", nValueReferences, valueReferences);
}

fmi3Status fmi3GetInt8(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3Int8 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetInt8", nValueReferences, valueReferences);
}

fmi3Status fmi3GetUInt8(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3UInt8 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetUInt8", nValueReferences, valueReferences);
}

fmi3Status fmi3GetInt16(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3Int16 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetInt16", nValueReferences, valueReferences);
}

fmi3Status fmi3GetUInt16(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3UInt16 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetUInt16", nValueReferences, valueReferences);
}

fmi3Status fmi3GetUInt32(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3UInt32 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetUInt32", nValueReferences, valueReferences);
}

fmi3Status fmi3GetInt64(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3Int64 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetInt64", nValueReferences, valueReferences);
}

fmi3Status fmi3GetUInt64(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3UInt64 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetUInt64", nValueReferences, valueReferences);
}

fmi3Status fmi3GetBoolean(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3Boolean values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetBoolean", nValueReferences, valueReferences);
}

fmi3Status fmi3GetString(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3String values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetString", nValueReferences, valueReferences);
}

fmi3Status fmi3GetBinary(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    size_t valueSizes[],
    fmi3Binary values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)valueSizes; (void)values; (void)nValues;
    return no_variables(instance, "fmi3GetBinary", nValueReferences, valueReferences);
}

fmi3Status fmi3GetClock(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3Clock values[])
{
    (void)valueReferences; (void)nValueReferences; (void)values;
    return no_variables(instance, "fmi3GetClock", nValueReferences, valueReferences);
}

fmi3Status fmi3SetFloat32(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3Float32 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetFloat32", nValueReferences, valueReferences);
}

fmi3Status fmi3SetInt8(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3Int8 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetInt8", nValueReferences, valueReferences);
}

fmi3Status fmi3SetUInt8(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3UInt8 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetUInt8", nValueReferences, valueReferences);
}

fmi3Status fmi3SetInt16(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3Int16 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetInt16", nValueReferences, valueReferences);
}

fmi3Status fmi3SetUInt16(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3UInt16 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetUInt16", nValueReferences, valueReferences);
}

fmi3Status fmi3SetUInt32(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3UInt32 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetUInt32", nValueReferences, valueReferences);
}

fmi3Status fmi3SetInt64(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3Int64 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetInt64", nValueReferences, valueReferences);
}

fmi3Status fmi3SetUInt64(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3UInt64 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetUInt64", nValueReferences, valueReferences);
}

fmi3Status fmi3SetBoolean(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3Boolean values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetBoolean", nValueReferences, valueReferences);
}

fmi3Status fmi3SetString(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3String values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetString", nValueReferences, valueReferences);
}

fmi3Status fmi3SetBinary(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const size_t valueSizes[],
    const fmi3Binary values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)valueSizes; (void)values; (void)nValues;
    return no_variables(instance, "fmi3SetBinary", nValueReferences, valueReferences);
}

fmi3Status fmi3SetClock(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3Clock values[])
{
    (void)valueReferences; (void)nValueReferences; (void)values;
    return no_variables(instance, "fmi3SetClock", nValueReferences, valueReferences);
}

fmi3Status fmi3GetNumberOfVariableDependencies(
    fmi3Instance instance,
    fmi3ValueReference valueReference,
    size_t* nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(
    fmi3Instance instance,
    fmi3ValueReference dependent,
    size_t elementIndicesOfDependent[],
    fmi3ValueReference independents[],
    size_t elementIndicesOfIndependents[],
    fmi3DependencyKind dependencyKinds[],
    size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(
    fmi3Instance instance,
    fmi3FMUState* FMUState)
{
    (void)FMUState;
    return unsupported(instance, "fmi3GetFMUState");
}

fmi3Status fmi3SetFMUState(
    fmi3Instance instance,
    fmi3FMUState FMUState)
{
    (void)FMUState;
    return unsupported(instance, "fmi3SetFMUState");
}

fmi3Status fmi3SerializedFMUStateSize(
    fmi3Instance instance,
    fmi3FMUState FMUState,
    size_t* size)
{
    (void)FMUState; (void)size;
    return unsupported(instance, "fmi3SerializedFMUStateSize");
}

fmi3Status fmi3SerializeFMUState(
    fmi3Instance instance,
    fmi3FMUState FMUState,
    fmi3Byte serializedState[],
    size_t size)
{
    (void)FMUState; (void)serializedState; (void)size;
    return unsupported(instance, "fmi3SerializeFMUState");
}

fmi3Status fmi3DeserializeFMUState(
    fmi3Instance instance,
    const fmi3Byte serializedState[],
    size_t size,
    fmi3FMUState* FMUState)
{
    (void)serializedState; (void)size; (void)FMUState;
    return unsupported(instance, "fmi3DeserializeFMUState");
}

fmi3Status fmi3GetDirectionalDerivative(
    fmi3Instance instance,
    const fmi3ValueReference unknowns[],
    size_t nUnknowns,
    const fmi3ValueReference knowns[],
    size_t nKnowns,
    const fmi3Float64 seed[],
    size_t nSeed,
    fmi3Float64 sensitivity[],
    size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(
    fmi3Instance instance,
    const fmi3ValueReference unknowns[],
    size_t nUnknowns,
    const fmi3ValueReference knowns[],
    size_t nKnowns,
    const fmi3Float64 seed[],
    size_t nSeed,
    fmi3Float64 sensitivity[],
    size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(
    fmi3Instance instance)
{

    return unsupported(instance, "fmi3EnterConfigurationMode");
}

fmi3Status fmi3ExitConfigurationMode(
    fmi3Instance instance)
{

    return unsupported(instance, "fmi3ExitConfigurationMode");
}

fmi3Status fmi3GetIntervalDecimal(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3Float64 intervals[],
    fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3UInt64 counters[],
    fmi3UInt64 resolutions[],
    fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3UInt64 counters[],
    fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3Float64 intervals[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3UInt64 counters[],
    const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3UInt64 counters[],
    const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(
    fmi3Instance instance)
{

    return unsupported(instance, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3UpdateDiscreteStates(
    fmi3Instance instance,
    fmi3Boolean* discreteStatesNeedUpdate,
    fmi3Boolean* terminateSimulation,
    fmi3Boolean* nominalsOfContinuousStatesChanged,
    fmi3Boolean* valuesOfContinuousStatesChanged,
    fmi3Boolean* nextEventTimeDefined,
    fmi3Float64* nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates");
}

fmi3Status fmi3EnterContinuousTimeMode(
    fmi3Instance instance)
{

    return unsupported(instance, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(
    fmi3Instance instance,
    fmi3Boolean noSetFMUStatePriorToCurrentPoint,
    fmi3Boolean* enterEventMode,
    fmi3Boolean* terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(
    fmi3Instance instance,
    fmi3Float64 time)
{
    (void)time;
    return unsupported(instance, "fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(
    fmi3Instance instance,
    const fmi3Float64 continuousStates[],
    size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(
    fmi3Instance instance,
    fmi3Float64 derivatives[],
    size_t nContinuousStates)
{
    (void)derivatives; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(
    fmi3Instance instance,
    fmi3Float64 eventIndicators[],
    size_t nEventIndicators)
{
    (void)eventIndicators; (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(
    fmi3Instance instance,
    fmi3Float64 continuousStates[],
    size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(
    fmi3Instance instance,
    fmi3Float64 nominals[],
    size_t nContinuousStates)
{
    (void)nominals; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(
    fmi3Instance instance,
    size_t* nEventIndicators)
{
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(
    fmi3Instance instance,
    size_t* nContinuousStates)
{
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates");
}

fmi3Status fmi3EnterStepMode(
    fmi3Instance instance)
{

    return unsupported(instance, "fmi3EnterStepMode");
}

fmi3Status fmi3GetOutputDerivatives(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3Int32 orders[],
    fmi3Float64 values[],
    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3ActivateModelPartition(
    fmi3Instance instance,
    fmi3ValueReference clockReference,
    fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition");
}

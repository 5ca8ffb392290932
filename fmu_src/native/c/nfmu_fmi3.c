/*
 * FMI 3.0 layer of the pilotfmu native FMUs (Co-Simulation without event mode, and Model Exchange
 * when NFMU_MODEL_EXCHANGE is 1) over nfmu_core.h.  Written by fmu_src/native (do not edit in an FMU:
 * regenerate).  Value reference 0 is `time`; the others follow in the order of nfmu_tables.h.
 *
 * Error policy: every function checks its instance pointer, the calling state and its arguments
 * before touching anything.  A rejected call returns fmi3Error, logs the reason through the
 * importer's logger and leaves the instance as it was.
 */
#include "fmi3Functions.h"
#include "nfmu_core.h"

#define MODE_STEP MODE_STEP_COMPLETE

static void fmi3_log(const NfmuInstance *inst, int error, const char *category, const char *text)
{
    fmi3LogMessageCallback logger = (fmi3LogMessageCallback)inst->logger;
    if (logger) logger(inst->env, error ? fmi3Error : fmi3OK, category, text);
}

static void *nfmu_calloc(size_t n, size_t size) { return calloc(n, size); }

static NfmuInstance *as_instance(fmi3Instance c)
{
    NfmuInstance *inst = (NfmuInstance *)c;
    return (inst == NULL || inst->magic != NFMU_INSTANCE_MAGIC) ? NULL : inst;
}

#define GET_INSTANCE                     \
    NfmuInstance *inst = as_instance(c); \
    if (inst == NULL) return fmi3Error;

#define CHECK_MODE(fname, allowed)                                                        \
    if (!(inst->d.mode & (allowed))) {                                                    \
        log_error(inst, "%s: not allowed in state '%s'", fname, mode_name(inst->d.mode)); \
        return fmi3Error;                                                                 \
    }                                                                                     \
    log_call(inst, "%s", fname)

#define ENTER(fname, allowed) \
    GET_INSTANCE              \
    CHECK_MODE(fname, allowed)

#define ENTER_KIND(fname, want, allowed)                                                                 \
    GET_INSTANCE                                                                                         \
    if (inst->d.kind != (want)) {                                                                        \
        log_error(inst, "%s: not available for a %s instance", fname,                                    \
                  inst->d.kind == KIND_ME ? "Model Exchange" : "Co-Simulation");                         \
        return fmi3Error;                                                                                \
    }                                                                                                    \
    CHECK_MODE(fname, allowed)

static int check_arrays(const NfmuInstance *inst, const char *fname, const fmi3ValueReference vr[], size_t nvr,
                        const void *values, size_t nvalues)
{
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        log_error(inst, "%s: valueReferences and values must not be NULL when nValueReferences = %lu", fname,
                  (unsigned long)nvr);
        return 0;
    }
    if (nvalues != nvr) {
        log_error(inst, "%s: every variable is a scalar, so nValues must equal nValueReferences = %lu, got %lu",
                  fname, (unsigned long)nvr, (unsigned long)nvalues);
        return 0;
    }
    return 1;
}

/* ---- inquiry, logging ------------------------------------------------------------------- */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    size_t i;
    int calls = 0;
    ENTER("fmi3SetDebugLogging", MODE_ANY);
    if (nCategories > 0 && categories == NULL) {
        log_error(inst, "fmi3SetDebugLogging: categories must not be NULL when nCategories > 0");
        return fmi3Error;
    }
    for (i = 0; i < nCategories; i++) {
        if (categories[i] != NULL && strcmp(categories[i], "logCalls") == 0) {
            calls = 1;
        } else if (categories[i] == NULL || strcmp(categories[i], "logStatusError") != 0) {
            log_error(inst, "fmi3SetDebugLogging: unknown log category '%s' (expected logStatusError or logCalls)",
                      categories[i] ? categories[i] : "(null)");
            return fmi3Error;
        }
    }
    inst->logging_on = loggingOn ? 1 : 0;
    inst->log_calls = nCategories == 0 ? 1 : calls;
    return fmi3OK;
}

/* ---- creation and destruction ------------------------------------------------------------ */
static void log_no_instance(fmi3LogMessageCallback logger, fmi3InstanceEnvironment env, const char *fmt, ...)
{
    char text[768];
    va_list ap;
    if (logger == NULL) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    logger(env, fmi3Error, "logStatusError", text);
}

static NfmuInstance *instantiate(fmi3String instanceName, fmi3String token, fmi3Boolean loggingOn,
                                 fmi3InstanceEnvironment env, fmi3LogMessageCallback logger, int kind)
{
    NfmuInstance *inst;
    size_t len;
    if (instanceName == NULL || instanceName[0] == '\0') {
        log_no_instance(logger, env, "fmi3Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (token == NULL || strcmp(token, NFMU_TOKEN) != 0) {
        log_no_instance(logger, env, "fmi3Instantiate: instantiationToken mismatch: expected '%s', got '%s'",
                        NFMU_TOKEN, token ? token : "(null)");
        return NULL;
    }
    if (kind == KIND_ME && NFMU_DELAY_START > 0.0) {
        log_no_instance(logger, env, "fmi3InstantiateModelExchange: Model Exchange is offered with delay = 0 only; "
                        "this FMU was built with delay = %g s (use Co-Simulation)", NFMU_DELAY_START);
        return NULL;
    }
    inst = (NfmuInstance *)calloc(1, sizeof(NfmuInstance));
    len = strlen(instanceName);
    if (inst == NULL || (inst->name = (char *)malloc(len + 1)) == NULL) {
        free(inst);
        log_no_instance(logger, env, "fmi3Instantiate: out of memory");
        return NULL;
    }
    memcpy(inst->name, instanceName, len + 1);
    inst->logger = (void (*)(void))logger;
    inst->env = env;
    inst->alloc = nfmu_calloc;
    inst->release = free;
    inst->log = fmi3_log;
    inst->logging_on = loggingOn ? 1 : 0;
    inst->log_calls = 1;
    set_defaults(inst, kind);
    inst->magic = NFMU_INSTANCE_MAGIC;
    log_call(inst, "fmi3Instantiate: %s (token %s)", NFMU_MODEL_IDENTIFIER, NFMU_TOKEN);
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)resourcePath;
    (void)visible;
    if (!NFMU_MODEL_EXCHANGE) {
        log_no_instance(logMessage, instanceEnvironment,
                        "fmi3InstantiateModelExchange: this FMU implements Co-Simulation only");
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage, KIND_ME);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed; /* never returns early */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed) {
        log_no_instance(logMessage, instanceEnvironment,
                        "fmi3InstantiateCoSimulation: eventModeUsed must be false (hasEventMode=false)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        log_no_instance(logMessage, instanceEnvironment,
                        "fmi3InstantiateCoSimulation: no intermediate variable access is provided");
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage, KIND_CS);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    log_no_instance(logMessage, instanceEnvironment,
                    "fmi3InstantiateScheduledExecution: this FMU does not implement Scheduled Execution");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c)
{
    NfmuInstance *inst = as_instance(c);
    if (inst == NULL) return;
    log_call(inst, "fmi3FreeInstance");
    inst->magic = NFMU_DEAD_MAGIC;
    free(inst->line.t);
    free(inst->line.v);
    free(inst->name);
    free(inst);
}

/* ---- initialisation, termination, reset ---------------------------------------------------- */
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    ENTER("fmi3EnterInitializationMode", MODE_INSTANTIATED);
    (void)toleranceDefined; /* fixed-step integration */
    (void)tolerance;
    if (!isfinite(startTime)) {
        log_error(inst, "fmi3EnterInitializationMode: startTime must be finite, got %g s", startTime);
        return fmi3Error;
    }
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)) {
        log_error(inst, "fmi3EnterInitializationMode: stopTime must be finite and >= startTime = %.17g s, got %g s",
                  startTime, stopTime);
        return fmi3Error;
    }
    inst->d.start_time = inst->d.time = startTime;
    inst->d.stop_defined = stopTimeDefined ? 1 : 0;
    inst->d.stop_time = stopTimeDefined ? stopTime : 0.0;
    inst->d.mode = MODE_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c)
{
    double x0[NFMU_A(NFMU_NX)], y0[NFMU_A(NFMU_NY)];
    ENTER("fmi3ExitInitializationMode", MODE_INIT);
    if (!configure(inst, "fmi3ExitInitializationMode", x0, y0)) return fmi3Error;
    memcpy(inst->d.x, x0, sizeof x0);
    memcpy(inst->d.y, y0, sizeof y0);
    line_clear(inst, delay_value(&inst->d));
    /* ME: into Event Mode; CS without event mode: into Step Mode (FMI 3.0, 3.2 and 4.2). */
    inst->d.mode = inst->d.kind == KIND_ME ? MODE_EVENT : MODE_STEP;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c)
{
    ENTER_KIND("fmi3EnterEventMode", KIND_ME, MODE_EVENT | MODE_CONTINUOUS);
    inst->d.mode = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c)
{
    ENTER("fmi3Terminate", MODE_RUNNING);
    inst->d.mode = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c)
{
    ENTER("fmi3Reset", MODE_ANY);
    set_defaults(inst, inst->d.kind);
    line_clear(inst, 0.0);
    return fmi3OK;
}
/* ---- getting and setting values ----------------------------------------------------------- */
/* x and y of the current point: in Initialization Mode those the configuration would give. */
static int values_now(NfmuInstance *inst, const char *fname, double *x, double *y)
{
    if (inst->d.mode == MODE_INIT) return configure(inst, fname, x, y);
    memcpy(x, inst->d.x, sizeof(double) * NFMU_A(NFMU_NX));
    if (inst->d.kind == KIND_ME) return current_outputs(inst, fname, y);
    memcpy(y, inst->d.y, sizeof(double) * NFMU_A(NFMU_NY));
    return 1;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 value[],
                          size_t nValues)
{
    size_t i;
    double x[NFMU_A(NFMU_NX)], y[NFMU_A(NFMU_NY)], dx[NFMU_A(NFMU_NX)] = {0};   /* = {0}: gcc cannot see that the derivatives fill it */
    int have_xy = 0, have_dx = 0;
    ENTER("fmi3GetFloat64", MODE_INIT | MODE_RUNNING | MODE_TERMINATED);
    if (!check_arrays(inst, "fmi3GetFloat64", vr, nvr, value, nValues)) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi3ValueReference)NFMU_NVR || (NFMU_VARS[vr[i]].type != T_REAL && NFMU_VARS[vr[i]].type != T_TIME)) {
            log_error(inst, "fmi3GetFloat64: no Float64 variable with value reference %u", vr[i]);
            return fmi3Error;
        }
    }
    for (i = 0; i < nvr; i++) {
        const NfmuVar *v = &NFMU_VARS[vr[i]];
        if ((v->kind == RK_Y || v->kind == RK_X || v->kind == RK_DX) && !have_xy) {
            if (!values_now(inst, "fmi3GetFloat64", x, y)) return fmi3Error;
            have_xy = 1;
        }
        if (v->type == T_TIME) {
            value[i] = inst->d.time;
            continue;
        }
        switch (v->kind) {
        case RK_U: value[i] = inst->d.u[v->index]; break;
        case RK_P: value[i] = inst->d.p[v->index]; break;
        case RK_MAXSTEP: value[i] = inst->d.max_step; break;
        case RK_DELAY: value[i] = inst->d.delay; break;
        case RK_Y: value[i] = y[v->index]; break;
        case RK_X: value[i] = x[v->index]; break;
        default:
            if (!have_dx) {
                int code = NFMU_DERIVATIVES(inst->d.time, x, inst->d.u, inst->d.p, dx);
                if (code != 0) {
                    log_error(inst, "fmi3GetFloat64: derivatives: %s", NFMU_ERROR_MESSAGE(code));
                    return fmi3Error;
                }
                have_dx = 1;
            }
            value[i] = dx[v->index];
        }
    }
    return fmi3OK;
}

static int parameter_settable(const NfmuInstance *inst, const char *fname, const char *name)
{
    if (!(inst->d.mode & (MODE_INSTANTIATED | MODE_INIT))) {
        log_error(inst, "%s: parameter '%s' is fixed: set it before fmi3ExitInitializationMode (state is '%s')",
                  fname, name, mode_name(inst->d.mode));
        return 0;
    }
    return 1;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 value[],
                          size_t nValues)
{
    size_t i;
    int input_set = 0;
    ENTER("fmi3SetFloat64", MODE_INSTANTIATED | MODE_INIT | MODE_RUNNING);
    if (!check_arrays(inst, "fmi3SetFloat64", vr, nvr, value, nValues)) return fmi3Error;
    /* Validate everything first: a rejected call changes nothing. */
    for (i = 0; i < nvr; i++) {
        const NfmuVar *v;
        if (vr[i] >= (fmi3ValueReference)NFMU_NVR || (NFMU_VARS[vr[i]].type != T_REAL && vr[i] != 0)) {
            log_error(inst, "fmi3SetFloat64: no Float64 variable with value reference %u", vr[i]);
            return fmi3Error;
        }
        v = &NFMU_VARS[vr[i]];
        if (vr[i] == 0) {
            log_error(inst, "fmi3SetFloat64: 'time' (vr 0) is the independent variable and cannot be set");
            return fmi3Error;
        }
        if (v->kind == RK_Y || v->kind == RK_X || v->kind == RK_DX) {
            log_error(inst, "fmi3SetFloat64: '%s' (vr %u) is %s and cannot be set%s", v->name, vr[i],
                      v->kind == RK_Y ? "an output" : (v->kind == RK_X ? "a state" : "a state derivative"),
                      (v->kind == RK_X && inst->d.kind == KIND_ME) ? " with fmi3SetFloat64 (use fmi3SetContinuousStates)"
                                                                    : "");
            return fmi3Error;
        }
        if ((v->kind == RK_P || v->kind == RK_MAXSTEP || v->kind == RK_DELAY) && !parameter_settable(inst, "fmi3SetFloat64", v->name))
            return fmi3Error;
        if (!isfinite(value[i])) {
            log_error(inst, "fmi3SetFloat64: value of '%s' (vr %u) must be finite, got %g", v->name, vr[i], value[i]);
            return fmi3Error;
        }
        if (v->kind == RK_MAXSTEP && !(value[i] > 0.0)) {
            log_error(inst, "fmi3SetFloat64: max_internal_step must be > 0 s, got %g s", value[i]);
            return fmi3Error;
        }
        if (v->kind == RK_DELAY && !(value[i] >= 0.0)) {
            log_error(inst, "fmi3SetFloat64: %s must be >= 0 s, got %g s", v->name, value[i]);
            return fmi3Error;
        }
        if (v->kind == RK_DELAY && value[i] > 0.0 && inst->d.kind == KIND_ME) {
            log_error(inst, "fmi3SetFloat64: Model Exchange is offered with %s = 0 only (use Co-Simulation for a "
                            "transport delay), got %g s", v->name, value[i]);
            return fmi3Error;
        }
    }
    for (i = 0; i < nvr; i++) {
        const NfmuVar *v = &NFMU_VARS[vr[i]];
        if (v->kind == RK_U) {
            inst->d.u[v->index] = value[i];
            input_set = 1;
        } else if (v->kind == RK_P) {
            inst->d.p[v->index] = value[i];
        } else if (v->kind == RK_DELAY) {
            inst->d.delay = value[i];
        } else {
            inst->d.max_step = value[i];
        }
    }
    /* Outputs with direct feedthrough follow a new input at once (as the pythonfmu vehicle does). */
    if (NFMU_REFRESH_ON_SET && input_set && inst->d.kind == KIND_CS && (inst->d.mode & MODE_STEP)) {
        double y[NFMU_A(NFMU_NY)];
        if (!current_outputs(inst, "fmi3SetFloat64", y)) return fmi3Error;
        memcpy(inst->d.y, y, sizeof y);
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean value[],
                          size_t nValues)
{
    size_t i;
    ENTER("fmi3GetBoolean", MODE_ANY);
    if (!check_arrays(inst, "fmi3GetBoolean", vr, nvr, value, nValues)) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi3ValueReference)NFMU_NVR || NFMU_VARS[vr[i]].type != T_BOOL) {
            log_error(inst, "fmi3GetBoolean: no Boolean variable with value reference %u", vr[i]);
            return fmi3Error;
        }
    }
    for (i = 0; i < nvr; i++) {
        const NfmuVar *b = &NFMU_VARS[vr[i]];
        value[i] = (b->kind == BK_LINEAR ? inst->d.linear : inst->d.p[b->index] != 0.0) ? fmi3True : fmi3False;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean value[],
                          size_t nValues)
{
    size_t i;
    ENTER("fmi3SetBoolean", MODE_ANY);
    if (!check_arrays(inst, "fmi3SetBoolean", vr, nvr, value, nValues)) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi3ValueReference)NFMU_NVR || NFMU_VARS[vr[i]].type != T_BOOL) {
            log_error(inst, "fmi3SetBoolean: no Boolean variable with value reference %u", vr[i]);
            return fmi3Error;
        }
        if (!parameter_settable(inst, "fmi3SetBoolean", NFMU_VARS[vr[i]].name)) return fmi3Error;
    }
    for (i = 0; i < nvr; i++) {
        const NfmuVar *b = &NFMU_VARS[vr[i]];
        if (b->kind == BK_LINEAR) inst->d.linear = value[i] ? 1 : 0;
        else inst->d.p[b->index] = value[i] ? 1.0 : 0.0;
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3String value[],
                         size_t nValues)
{
    size_t i;
    ENTER("fmi3GetString", MODE_ANY);
    if (!check_arrays(inst, "fmi3GetString", vr, nvr, value, nValues)) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi3ValueReference)NFMU_NVR || NFMU_VARS[vr[i]].type != T_STRING) {
            log_error(inst, "fmi3GetString: no String variable with value reference %u", vr[i]);
            return fmi3Error;
        }
    }
    for (i = 0; i < nvr; i++) value[i] = inst->d.s[NFMU_VARS[vr[i]].index];
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3String value[],
                         size_t nValues)
{
    size_t i;
    ENTER("fmi3SetString", MODE_ANY);
    if (!check_arrays(inst, "fmi3SetString", vr, nvr, value, nValues)) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi3ValueReference)NFMU_NVR || NFMU_VARS[vr[i]].type != T_STRING) {
            log_error(inst, "fmi3SetString: no String variable with value reference %u", vr[i]);
            return fmi3Error;
        }
        if (!parameter_settable(inst, "fmi3SetString", NFMU_VARS[vr[i]].name)) return fmi3Error;
        if (value[i] == NULL || strlen(value[i]) >= NFMU_STRLEN) {
            log_error(inst, "fmi3SetString: '%s' must be a string of at most %d characters", NFMU_VARS[vr[i]].name,
                      NFMU_STRLEN - 1);
            return fmi3Error;
        }
    }
    for (i = 0; i < nvr; i++) strcpy(inst->d.s[NFMU_VARS[vr[i]].index], value[i]);
    return fmi3OK;
}


/* No variables of the other types: a call with value references is rejected. */
#define NO_VARIABLES(fname, type_name, ctype, constness)                                                     \
    fmi3Status fname(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, constness ctype values[],     \
                     size_t nValues)                                                                         \
    {                                                                                                        \
        ENTER(#fname, MODE_ANY);                                                                             \
        if (!check_arrays(inst, #fname, vr, nvr, (const void *)values, nValues)) return fmi3Error;           \
        if (nvr > 0) {                                                                                       \
            log_error(inst, "%s: this FMU has no " type_name " variables (got value reference %u)", #fname,  \
                      vr[0]);                                                                                \
            return fmi3Error;                                                                                \
        }                                                                                                    \
        return fmi3OK;                                                                                       \
    }
#define NOTHING
NO_VARIABLES(fmi3GetFloat32, "Float32", fmi3Float32, NOTHING)
NO_VARIABLES(fmi3GetInt8, "Int8", fmi3Int8, NOTHING)
NO_VARIABLES(fmi3GetUInt8, "UInt8", fmi3UInt8, NOTHING)
NO_VARIABLES(fmi3GetInt16, "Int16", fmi3Int16, NOTHING)
NO_VARIABLES(fmi3GetUInt16, "UInt16", fmi3UInt16, NOTHING)
NO_VARIABLES(fmi3GetInt32, "Int32", fmi3Int32, NOTHING)
NO_VARIABLES(fmi3GetUInt32, "UInt32", fmi3UInt32, NOTHING)
NO_VARIABLES(fmi3GetInt64, "Int64", fmi3Int64, NOTHING)
NO_VARIABLES(fmi3GetUInt64, "UInt64", fmi3UInt64, NOTHING)
NO_VARIABLES(fmi3SetFloat32, "Float32", fmi3Float32, const)
NO_VARIABLES(fmi3SetInt8, "Int8", fmi3Int8, const)
NO_VARIABLES(fmi3SetUInt8, "UInt8", fmi3UInt8, const)
NO_VARIABLES(fmi3SetInt16, "Int16", fmi3Int16, const)
NO_VARIABLES(fmi3SetUInt16, "UInt16", fmi3UInt16, const)
NO_VARIABLES(fmi3SetInt32, "Int32", fmi3Int32, const)
NO_VARIABLES(fmi3SetUInt32, "UInt32", fmi3UInt32, const)
NO_VARIABLES(fmi3SetInt64, "Int64", fmi3Int64, const)
NO_VARIABLES(fmi3SetUInt64, "UInt64", fmi3UInt64, const)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues)
{
    (void)valueSizes;
    ENTER("fmi3GetBinary", MODE_ANY);
    if (!check_arrays(inst, "fmi3GetBinary", vr, nvr, (const void *)values, nValues)) return fmi3Error;
    if (nvr > 0) {
        log_error(inst, "fmi3GetBinary: this FMU has no Binary variables");
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes;
    ENTER("fmi3SetBinary", MODE_ANY);
    if (!check_arrays(inst, "fmi3SetBinary", vr, nvr, (const void *)values, nValues)) return fmi3Error;
    if (nvr > 0) {
        log_error(inst, "fmi3SetBinary: this FMU has no Binary variables");
        return fmi3Error;
    }
    return fmi3OK;
}

#define UNSUPPORTED(fname, why, ...)              \
    fmi3Status fname(fmi3Instance c, __VA_ARGS__) \
    {                                             \
        ENTER(#fname, MODE_ANY);                  \
        log_error(inst, "%s: %s", #fname, why);   \
        return fmi3Error;                         \
    }
#define NO_CLOCKS "this FMU has no clocks"
UNSUPPORTED(fmi3GetClock, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
UNSUPPORTED(fmi3SetClock, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
UNSUPPORTED(fmi3GetIntervalDecimal, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 i[],
            fmi3IntervalQualifier q[])
UNSUPPORTED(fmi3GetIntervalFraction, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 a[],
            fmi3UInt64 b[], fmi3IntervalQualifier q[])
UNSUPPORTED(fmi3GetShiftDecimal, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 s[])
UNSUPPORTED(fmi3GetShiftFraction, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 a[],
            fmi3UInt64 b[])
UNSUPPORTED(fmi3SetIntervalDecimal, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 i[])
UNSUPPORTED(fmi3SetIntervalFraction, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 a[],
            const fmi3UInt64 b[])
UNSUPPORTED(fmi3SetShiftDecimal, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 s[])
UNSUPPORTED(fmi3SetShiftFraction, NO_CLOCKS, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 a[],
            const fmi3UInt64 b[])
UNSUPPORTED(fmi3ActivateModelPartition, "this FMU does not implement Scheduled Execution",
            fmi3ValueReference clockReference, fmi3Float64 activationTime)
UNSUPPORTED(fmi3GetNumberOfVariableDependencies, "not provided: see ModelStructure in modelDescription.xml",
            fmi3ValueReference valueReference, size_t *n)
UNSUPPORTED(fmi3GetVariableDependencies, "not provided: see ModelStructure in modelDescription.xml",
            fmi3ValueReference dependent, size_t a[], fmi3ValueReference b[], size_t d[], fmi3DependencyKind k[],
            size_t n)
UNSUPPORTED(fmi3GetDirectionalDerivative, "not provided (providesDirectionalDerivatives=false)",
            const fmi3ValueReference u[], size_t nu, const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[],
            size_t ns, fmi3Float64 r[], size_t nr)
UNSUPPORTED(fmi3GetAdjointDerivative, "not provided (providesAdjointDerivatives=false)",
            const fmi3ValueReference u[], size_t nu, const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[],
            size_t ns, fmi3Float64 r[], size_t nr)
UNSUPPORTED(fmi3GetOutputDerivatives, "not provided (maxOutputDerivativeOrder=0)",
            const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 orders[], fmi3Float64 values[],
            size_t nValues)

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c)
{
    ENTER("fmi3EnterConfigurationMode", MODE_ANY);
    log_error(inst, "fmi3EnterConfigurationMode: this FMU has no structural parameters");
    return fmi3Error;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance c)
{
    ENTER("fmi3ExitConfigurationMode", MODE_ANY);
    log_error(inst, "fmi3ExitConfigurationMode: this FMU has no structural parameters");
    return fmi3Error;
}
/* ---- FMU state ---------------------------------------------------------------------------- */
static fmi3Status store_snapshot(NfmuInstance *inst, const char *fname, fmi3FMUState *FMUState)
{
    Snapshot *snap;
    int fresh = 0;
    if (FMUState == NULL) {
        log_error(inst, "%s: FMUState pointer must not be NULL", fname);
        return fmi3Error;
    }
    if (*FMUState != NULL) {
        snap = as_snapshot(*FMUState); /* reuse the importer's snapshot, as FMI 2.0 allows */
        if (snap == NULL) {
            log_error(inst, "%s: *FMUState is neither NULL nor a state of this FMU", fname);
            return fmi3Error;
        }
    } else {
        snap = new_snapshot(inst);
        fresh = 1;
    }
    if (snap == NULL || !fill_snapshot(inst, snap, &inst->d, inst->line.t, inst->line.v, 1)) {
        if (snap && fresh) free_snapshot(inst, snap);
        log_error(inst, "%s: out of memory", fname);
        return fmi3Error;
    }
    *FMUState = snap;
    return fmi3OK;
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    ENTER("fmi3GetFMUState", MODE_ANY);
    return store_snapshot(inst, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState)
{
    Snapshot *snap;
    ENTER("fmi3SetFMUState", MODE_ANY);
    snap = as_snapshot(FMUState);
    if (snap == NULL) {
        log_error(inst, "fmi3SetFMUState: FMUState is NULL or not a state of this FMU");
        return fmi3Error;
    }
    if (snap->d.kind != inst->d.kind) {
        log_error(inst, "fmi3SetFMUState: the state was taken from a %s instance, this one is %s",
                  snap->d.kind == KIND_ME ? "Model Exchange" : "Co-Simulation",
                  inst->d.kind == KIND_ME ? "Model Exchange" : "Co-Simulation");
        return fmi3Error;
    }
    if (!restore_snapshot(inst, snap)) {
        log_error(inst, "fmi3SetFMUState: out of memory");
        return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    Snapshot *snap;
    ENTER("fmi3FreeFMUState", MODE_ANY);
    if (FMUState == NULL) {
        log_error(inst, "fmi3FreeFMUState: FMUState pointer must not be NULL");
        return fmi3Error;
    }
    if (*FMUState == NULL) return fmi3OK;
    snap = as_snapshot(*FMUState);
    if (snap == NULL) {
        log_error(inst, "fmi3FreeFMUState: *FMUState is not a state of this FMU (already freed?)");
        return fmi3Error;
    }
    free_snapshot(inst, snap);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size)
{
    Snapshot *snap;
    ENTER("fmi3SerializedFMUStateSize", MODE_ANY);
    snap = as_snapshot(FMUState);
    if (snap == NULL) {
        log_error(inst, "fmi3SerializedFMUStateSize: FMUState is NULL or not a state of this FMU");
        return fmi3Error;
    }
    if (size == NULL) {
        log_error(inst, "fmi3SerializedFMUStateSize: size pointer must not be NULL");
        return fmi3Error;
    }
    *size = serial_size(snap);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size)
{
    Snapshot *snap;
    ENTER("fmi3SerializeFMUState", MODE_ANY);
    snap = as_snapshot(FMUState);
    if (snap == NULL) {
        log_error(inst, "fmi3SerializeFMUState: FMUState is NULL or not a state of this FMU");
        return fmi3Error;
    }
    if (serializedState == NULL || size != serial_size(snap)) {
        log_error(inst, "fmi3SerializeFMUState: expected a buffer of %lu bytes, got %lu bytes at %p",
                  (unsigned long)serial_size(snap), (unsigned long)size, (void *)serializedState);
        return fmi3Error;
    }
    serialize(snap, (unsigned char *)serializedState);
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    Snapshot *snap;
    int rc, fresh = 0;
    ENTER("fmi3DeserializeFMUState", MODE_ANY);
    if (serializedState == NULL || FMUState == NULL) {
        log_error(inst, "fmi3DeserializeFMUState: serializedState and FMUState must not be NULL");
        return fmi3Error;
    }
    if (*FMUState != NULL) {
        snap = as_snapshot(*FMUState);
        if (snap == NULL) {
            log_error(inst, "fmi3DeserializeFMUState: *FMUState is neither NULL nor a state of this FMU");
            return fmi3Error;
        }
    } else {
        snap = new_snapshot(inst);
        fresh = 1;
        if (snap == NULL) {
            log_error(inst, "fmi3DeserializeFMUState: out of memory");
            return fmi3Error;
        }
    }
    rc = deserialize(inst, (const unsigned char *)serializedState, size, snap);
    if (rc != 0) {
        if (fresh) free_snapshot(inst, snap);
        log_error(inst, "fmi3DeserializeFMUState: %s",
                  rc == 1 ? "the data was not serialised by this FMU (wrong size, tag or GUID)"
                          : (rc == 2 ? "the serialised state is corrupt (non-finite values or invalid mode)"
                                     : "out of memory"));
        return fmi3Error;
    }
    *FMUState = snap;
    return fmi3OK;
}


/* ---- discrete states (no events) ---------------------------------------------------------- */
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c)
{
    ENTER("fmi3EvaluateDiscreteStates", MODE_EVENT | MODE_STEP);
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    ENTER_KIND("fmi3UpdateDiscreteStates", KIND_ME, MODE_EVENT);
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime) {
        log_error(inst, "fmi3UpdateDiscreteStates: every output pointer must be non-NULL");
        return fmi3Error;
    }
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

/* ---- Model Exchange (no events; delay = 0 only) --------------------------------------------- */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c)
{
    ENTER_KIND("fmi3EnterContinuousTimeMode", KIND_ME, MODE_EVENT);
    inst->d.mode = MODE_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    ENTER_KIND("fmi3CompletedIntegratorStep", KIND_ME, MODE_CONTINUOUS);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (enterEventMode == NULL || terminateSimulation == NULL) {
        log_error(inst, "fmi3CompletedIntegratorStep: enterEventMode and terminateSimulation must not be NULL");
        return fmi3Error;
    }
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time)
{
    ENTER_KIND("fmi3SetTime", KIND_ME, MODE_EVENT | MODE_CONTINUOUS);
    if (!isfinite(time)) {
        log_error(inst, "fmi3SetTime: time must be finite, got %g s", time);
        return fmi3Error;
    }
    inst->d.time = time;
    return fmi3OK;
}

static int check_nx(const NfmuInstance *inst, const char *fname, const void *array, size_t n, size_t expected)
{
    if (n != expected) {
        log_error(inst, "%s: the array length must be %lu, got %lu", fname, (unsigned long)expected,
                  (unsigned long)n);
        return 0;
    }
    if (n > 0 && array == NULL) {
        log_error(inst, "%s: the array must not be NULL", fname);
        return 0;
    }
    return 1;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx)
{
    size_t i;
    ENTER_KIND("fmi3SetContinuousStates", KIND_ME, MODE_CONTINUOUS);
    if (!check_nx(inst, "fmi3SetContinuousStates", x, nx, NFMU_NX)) return fmi3Error;
    for (i = 0; i < nx; i++) {
        if (!isfinite(x[i])) {
            log_error(inst, "fmi3SetContinuousStates: state '%s' must be finite, got %g", state_name((int)i), x[i]);
            return fmi3Error;
        }
    }
    for (i = 0; i < nx; i++) inst->d.x[i] = x[i];
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[], size_t nx)
{
    double dx[NFMU_A(NFMU_NX)];
    size_t i;
    ENTER_KIND("fmi3GetContinuousStateDerivatives", KIND_ME, MODE_INIT | MODE_EVENT | MODE_CONTINUOUS |
               MODE_TERMINATED);
    if (!check_nx(inst, "fmi3GetContinuousStateDerivatives", derivatives, nx, NFMU_NX)) return fmi3Error;
    if (inst->d.mode == MODE_INIT) {
        double x0[NFMU_A(NFMU_NX)], y0[NFMU_A(NFMU_NY)];
        int code;
        if (!configure(inst, "fmi3GetContinuousStateDerivatives", x0, y0)) return fmi3Error;
        code = NFMU_DERIVATIVES(inst->d.time, x0, inst->d.u, inst->d.p, dx);
        if (code != 0) {
            log_error(inst, "fmi3GetContinuousStateDerivatives: %s", NFMU_ERROR_MESSAGE(code));
            return fmi3Error;
        }
    } else if (!current_derivatives(inst, "fmi3GetContinuousStateDerivatives", dx)) {
        return fmi3Error;
    }
    for (i = 0; i < nx; i++) derivatives[i] = dx[i];
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[], size_t ni)
{
    ENTER_KIND("fmi3GetEventIndicators", KIND_ME, MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_TERMINATED);
    return check_nx(inst, "fmi3GetEventIndicators", eventIndicators, ni, 0) ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx)
{
    double x0[NFMU_A(NFMU_NX)], y0[NFMU_A(NFMU_NY)];
    size_t i;
    ENTER_KIND("fmi3GetContinuousStates", KIND_ME, MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_TERMINATED);
    if (!check_nx(inst, "fmi3GetContinuousStates", x, nx, NFMU_NX)) return fmi3Error;
    if (!values_now(inst, "fmi3GetContinuousStates", x0, y0)) return fmi3Error;
    for (i = 0; i < nx; i++) x[i] = x0[i];
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx)
{
    size_t i;
    ENTER_KIND("fmi3GetNominalsOfContinuousStates", KIND_ME, MODE_ANY);
    if (!check_nx(inst, "fmi3GetNominalsOfContinuousStates", nominals, nx, NFMU_NX)) return fmi3Error;
    for (i = 0; i < nx; i++) nominals[i] = NFMU_X_NOMINAL[i];
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n)
{
    ENTER("fmi3GetNumberOfEventIndicators", MODE_ANY);
    if (n == NULL) {
        log_error(inst, "fmi3GetNumberOfEventIndicators: n must not be NULL");
        return fmi3Error;
    }
    *n = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n)
{
    ENTER("fmi3GetNumberOfContinuousStates", MODE_ANY);
    if (n == NULL) {
        log_error(inst, "fmi3GetNumberOfContinuousStates: n must not be NULL");
        return fmi3Error;
    }
    *n = NFMU_MODEL_EXCHANGE ? (size_t)NFMU_NX : 0;
    return fmi3OK;
}

/* ---- Co-Simulation ---------------------------------------------------------------------- */
fmi3Status fmi3EnterStepMode(fmi3Instance c)
{
    ENTER_KIND("fmi3EnterStepMode", KIND_CS, MODE_STEP);
    return fmi3OK; /* without event mode the instance is always in step mode */
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    const double tc = currentCommunicationPoint, h = communicationStepSize;
    ENTER_KIND("fmi3DoStep", KIND_CS, MODE_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        log_error(inst, "fmi3DoStep: every output pointer must be non-NULL");
        return fmi3Error;
    }
    if (!isfinite(tc) || !isfinite(h) || !(h > 0.0)) {
        log_error(inst, "fmi3DoStep: need a finite currentCommunicationPoint and a finite step > 0 s, got %g, %g",
                  tc, h);
        return fmi3Error;
    }
    if (fabs(tc - inst->d.time) > NFMU_TIME_SLACK * fmax(1.0, fabs(inst->d.time))) {
        log_error(inst, "fmi3DoStep: currentCommunicationPoint must be the current time %.17g s, got %.17g s",
                  inst->d.time, tc);
        return fmi3Error;
    }
    if (inst->d.stop_defined && tc + h > inst->d.stop_time + NFMU_TIME_SLACK * fmax(1.0, fabs(inst->d.stop_time))) {
        log_error(inst, "fmi3DoStep: step to %.17g s goes beyond the stop time %.17g s", tc + h, inst->d.stop_time);
        return fmi3Error;
    }
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    if (!do_step(inst, "fmi3DoStep", tc, h)) {
        *lastSuccessfulTime = tc;
        return fmi3Error;
    }
    *lastSuccessfulTime = inst->d.time;
    return fmi3OK;
}

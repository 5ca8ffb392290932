/*
 * FMI 2.0 layer of the pilotfmu native FMUs (Co-Simulation, and Model Exchange when
 * NFMU_MODEL_EXCHANGE is 1) over nfmu_core.h.  Written by fmu_src/native (do not edit in an FMU:
 * regenerate).  Value references: Real, Boolean and String each number their variables from 0 in
 * the order of nfmu_config.h (FMI 2.0 value references are per type).
 *
 * Error policy: every function checks its instance pointer, the calling state and its arguments
 * before touching anything.  A rejected call returns fmi2Error, logs the reason through the
 * importer's logger and leaves the instance as it was.
 */
#include "fmi2Functions.h"
#include "nfmu_core.h"

static void fmi2_log(const NfmuInstance *inst, int error, const char *category, const char *text)
{
    fmi2CallbackLogger logger = (fmi2CallbackLogger)inst->logger;
    if (logger) logger(inst->env, inst->name ? inst->name : "?", error ? fmi2Error : fmi2OK, category, text);
}

static NfmuInstance *as_instance(fmi2Component c)
{
    NfmuInstance *inst = (NfmuInstance *)c;
    if (inst == NULL || inst->magic != NFMU_INSTANCE_MAGIC) return NULL;
    return inst;
}

#define GET_INSTANCE                       \
    NfmuInstance *inst = as_instance(c);   \
    if (inst == NULL) return fmi2Error;

#define CHECK_MODE(fname, allowed)                                                        \
    if (!(inst->d.mode & (allowed))) {                                                    \
        log_error(inst, "%s: not allowed in state '%s'", fname, mode_name(inst->d.mode)); \
        return fmi2Error;                                                                 \
    }                                                                                     \
    log_call(inst, "%s", fname)

#define ENTER(fname, allowed) \
    GET_INSTANCE              \
    CHECK_MODE(fname, allowed)

#define ENTER_ME(fname, allowed)                                                                         \
    GET_INSTANCE                                                                                         \
    if (inst->d.kind != KIND_ME) {                                                                       \
        log_error(inst, "%s: this instance was created for Co-Simulation (fmuType = fmi2CoSimulation); "   \
                        "Model Exchange calls need an fmi2ModelExchange instance",                       \
                  fname);                                                                                \
        return fmi2Error;                                                                                \
    }                                                                                                    \
    CHECK_MODE(fname, allowed)

static int check_vr_args(const NfmuInstance *inst, const char *fname, const fmi2ValueReference vr[], size_t nvr,
                         const void *value)
{
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        log_error(inst, "%s: vr and value arrays must not be NULL when nvr = %lu > 0", fname, (unsigned long)nvr);
        return 0;
    }
    return 1;
}

/* ---- inquiry ------------------------------------------------------------------------------ */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    size_t i;
    int calls = 0;
    ENTER("fmi2SetDebugLogging", MODE_ANY);
    if (nCategories > 0 && categories == NULL) {
        log_error(inst, "fmi2SetDebugLogging: categories must not be NULL when nCategories = %lu",
                  (unsigned long)nCategories);
        return fmi2Error;
    }
    for (i = 0; i < nCategories; i++) {
        if (categories[i] == NULL) {
            log_error(inst, "fmi2SetDebugLogging: category %lu is NULL", (unsigned long)i);
            return fmi2Error;
        }
        if (strcmp(categories[i], "logCalls") == 0) {
            calls = 1;
        } else if (strcmp(categories[i], "logStatusError") != 0) {
            log_error(inst, "fmi2SetDebugLogging: unknown log category '%s' (expected logStatusError or logCalls)",
                      categories[i]);
            return fmi2Error;
        }
    }
    inst->logging_on = loggingOn ? 1 : 0;
    inst->log_calls = (nCategories == 0) ? 1 : calls;
    return fmi2OK;
}

/* ---- creation and destruction -------------------------------------------------------------- */
static void log_no_instance(const fmi2CallbackFunctions *functions, fmi2String instanceName, const char *fmt, ...)
{
    char text[768];
    va_list ap;
    if (functions == NULL || functions->logger == NULL) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?", fmi2Error,
                      "logStatusError", "%s", text);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    NfmuInstance *inst;
    size_t len;
    (void)fmuResourceLocation; /* the model needs no resources */
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        log_no_instance(functions, instanceName,
                        "fmi2Instantiate: functions->allocateMemory and ->freeMemory are required");
        return NULL;
    }
    if (instanceName == NULL || instanceName[0] == '\0') {
        log_no_instance(functions, instanceName, "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && !(NFMU_MODEL_EXCHANGE && fmuType == fmi2ModelExchange)) {
        log_no_instance(functions, instanceName,
                        "fmi2Instantiate: fmuType must be fmi2CoSimulation (%d)%s, got %d%s", (int)fmi2CoSimulation,
                        NFMU_MODEL_EXCHANGE ? " or fmi2ModelExchange (0)" : "", (int)fmuType,
                        NFMU_MODEL_EXCHANGE ? "" : ": this FMU implements Co-Simulation only");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, NFMU_TOKEN) != 0) {
        log_no_instance(functions, instanceName, "fmi2Instantiate: GUID mismatch: expected '%s', got '%s'",
                        NFMU_TOKEN, fmuGUID ? fmuGUID : "(null)");
        return NULL;
    }
    if (fmuType == fmi2ModelExchange && NFMU_DELAY_START > 0.0) {
        log_no_instance(functions, instanceName,
                        "fmi2Instantiate: Model Exchange is offered with delay = 0 only; this FMU was built with "
                        "delay = %g s (use Co-Simulation)", NFMU_DELAY_START);
        return NULL;
    }
    inst = (NfmuInstance *)functions->allocateMemory(1, sizeof(NfmuInstance));
    if (inst == NULL) {
        log_no_instance(functions, instanceName, "fmi2Instantiate: out of memory");
        return NULL;
    }
    len = strlen(instanceName);
    inst->name = (char *)functions->allocateMemory(len + 1, 1);
    if (inst->name == NULL) {
        functions->freeMemory(inst);
        log_no_instance(functions, instanceName, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memcpy(inst->name, instanceName, len + 1);
    inst->logger = (void (*)(void))functions->logger;
    inst->env = functions->componentEnvironment;
    inst->alloc = functions->allocateMemory;
    inst->release = functions->freeMemory;
    inst->log = fmi2_log;
    inst->logging_on = loggingOn ? 1 : 0;
    inst->log_calls = 1;
    inst->line.cap = 0;
    inst->line.t = inst->line.v = NULL;
    set_defaults(inst, fmuType == fmi2ModelExchange ? KIND_ME : KIND_CS);
    inst->magic = NFMU_INSTANCE_MAGIC;
    log_call(inst, "fmi2Instantiate: %s (GUID %s)", NFMU_MODEL_IDENTIFIER, NFMU_TOKEN);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    NfmuInstance *inst = as_instance(c);
    if (inst == NULL) return;
    log_call(inst, "fmi2FreeInstance");
    inst->magic = NFMU_DEAD_MAGIC;
    if (inst->line.t) inst->release(inst->line.t);
    if (inst->line.v) inst->release(inst->line.v);
    inst->release(inst->name);
    inst->release(inst);
}

/* ---- initialisation, termination, reset ---------------------------------------------------- */
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    ENTER("fmi2SetupExperiment", MODE_INSTANTIATED);
    (void)toleranceDefined; /* fixed-step integration: the tolerance is not used */
    (void)tolerance;
    if (!isfinite(startTime)) {
        log_error(inst, "fmi2SetupExperiment: startTime must be finite, got %g s", startTime);
        return fmi2Error;
    }
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)) {
        log_error(inst, "fmi2SetupExperiment: stopTime must be finite and >= startTime = %.17g s, got %g s",
                  startTime, stopTime);
        return fmi2Error;
    }
    inst->d.start_time = startTime;
    inst->d.time = startTime;
    inst->d.stop_defined = stopTimeDefined ? 1 : 0;
    inst->d.stop_time = stopTimeDefined ? stopTime : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ENTER("fmi2EnterInitializationMode", MODE_INSTANTIATED);
    inst->d.time = inst->d.start_time;
    inst->d.mode = MODE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    double x0[NFMU_A(NFMU_NX)], y0[NFMU_A(NFMU_NY)];
    ENTER("fmi2ExitInitializationMode", MODE_INIT);
    if (!configure(inst, "fmi2ExitInitializationMode", x0, y0)) return fmi2Error;
    memcpy(inst->d.x, x0, sizeof x0);
    memcpy(inst->d.y, y0, sizeof y0);
    line_clear(inst, delay_value(&inst->d));
    /* Model Exchange leaves initialisation into Event Mode (FMI 2.0, 3.2.3). */
    inst->d.mode = inst->d.kind == KIND_ME ? MODE_EVENT : MODE_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    ENTER("fmi2Terminate", MODE_RUNNING);
    inst->d.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    ENTER("fmi2Reset", MODE_ANY);
    set_defaults(inst, inst->d.kind);
    line_clear(inst, 0.0);
    return fmi2OK;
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

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    size_t i;
    double x[NFMU_A(NFMU_NX)], y[NFMU_A(NFMU_NY)], dx[NFMU_A(NFMU_NX)] = {0};   /* = {0}: gcc cannot see that the derivatives fill it */
    int have_xy = 0, have_dx = 0;
    ENTER("fmi2GetReal", MODE_INIT | MODE_RUNNING | MODE_TERMINATED);
    if (!check_vr_args(inst, "fmi2GetReal", vr, nvr, value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi2ValueReference)NFMU_NVR || NFMU_VARS[vr[i]].type != T_REAL) {
            log_error(inst, "fmi2GetReal: no Real variable with value reference %u", vr[i]);
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) {
        const NfmuVar *v = &NFMU_VARS[vr[i]];
        if ((v->kind == RK_Y || v->kind == RK_X || v->kind == RK_DX) && !have_xy) {
            if (!values_now(inst, "fmi2GetReal", x, y)) return fmi2Error;
            have_xy = 1;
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
                    log_error(inst, "fmi2GetReal: derivatives: %s", NFMU_ERROR_MESSAGE(code));
                    return fmi2Error;
                }
                have_dx = 1;
            }
            value[i] = dx[v->index];
        }
    }
    return fmi2OK;
}

static int parameter_settable(const NfmuInstance *inst, const char *fname, const char *name)
{
    if (!(inst->d.mode & (MODE_INSTANTIATED | MODE_INIT))) {
        log_error(inst, "%s: parameter '%s' is fixed: set it before fmi2ExitInitializationMode (state is '%s')",
                  fname, name, mode_name(inst->d.mode));
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    size_t i;
    int input_set = 0;
    ENTER("fmi2SetReal", MODE_INSTANTIATED | MODE_INIT | MODE_RUNNING);
    if (!check_vr_args(inst, "fmi2SetReal", vr, nvr, value)) return fmi2Error;
    /* Validate everything first: a rejected call changes nothing. */
    for (i = 0; i < nvr; i++) {
        const NfmuVar *v;
        if (vr[i] >= (fmi2ValueReference)NFMU_NVR || NFMU_VARS[vr[i]].type != T_REAL) {
            log_error(inst, "fmi2SetReal: no Real variable with value reference %u", vr[i]);
            return fmi2Error;
        }
        v = &NFMU_VARS[vr[i]];
        if (v->kind == RK_Y || v->kind == RK_X || v->kind == RK_DX) {
            log_error(inst, "fmi2SetReal: '%s' (vr %u) is %s and cannot be set%s", v->name, vr[i],
                      v->kind == RK_Y ? "an output" : (v->kind == RK_X ? "a state" : "a state derivative"),
                      (v->kind == RK_X && inst->d.kind == KIND_ME) ? " with fmi2SetReal (use fmi2SetContinuousStates)"
                                                                    : "");
            return fmi2Error;
        }
        if ((v->kind == RK_P || v->kind == RK_MAXSTEP || v->kind == RK_DELAY) && !parameter_settable(inst, "fmi2SetReal", v->name))
            return fmi2Error;
        if (!isfinite(value[i])) {
            log_error(inst, "fmi2SetReal: value of '%s' (vr %u) must be finite, got %g", v->name, vr[i], value[i]);
            return fmi2Error;
        }
        if (v->kind == RK_MAXSTEP && !(value[i] > 0.0)) {
            log_error(inst, "fmi2SetReal: max_internal_step must be > 0 s, got %g s", value[i]);
            return fmi2Error;
        }
        if (v->kind == RK_DELAY && !(value[i] >= 0.0)) {
            log_error(inst, "fmi2SetReal: %s must be >= 0 s, got %g s", v->name, value[i]);
            return fmi2Error;
        }
        if (v->kind == RK_DELAY && value[i] > 0.0 && inst->d.kind == KIND_ME) {
            log_error(inst, "fmi2SetReal: Model Exchange is offered with %s = 0 only (use Co-Simulation for a "
                            "transport delay), got %g s", v->name, value[i]);
            return fmi2Error;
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
    if (NFMU_REFRESH_ON_SET && input_set && inst->d.kind == KIND_CS && (inst->d.mode & MODE_STEP_COMPLETE)) {
        double y[NFMU_A(NFMU_NY)];
        if (!current_outputs(inst, "fmi2SetReal", y)) return fmi2Error;
        memcpy(inst->d.y, y, sizeof y);
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    size_t i;
    ENTER("fmi2GetBoolean", MODE_ANY);
    if (!check_vr_args(inst, "fmi2GetBoolean", vr, nvr, value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi2ValueReference)NFMU_NVR || NFMU_VARS[vr[i]].type != T_BOOL) {
            log_error(inst, "fmi2GetBoolean: no Boolean variable with value reference %u", vr[i]);
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) {
        const NfmuVar *b = &NFMU_VARS[vr[i]];
        value[i] = (b->kind == BK_LINEAR ? inst->d.linear : inst->d.p[b->index] != 0.0) ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    size_t i;
    ENTER("fmi2SetBoolean", MODE_ANY);
    if (!check_vr_args(inst, "fmi2SetBoolean", vr, nvr, value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi2ValueReference)NFMU_NVR || NFMU_VARS[vr[i]].type != T_BOOL) {
            log_error(inst, "fmi2SetBoolean: no Boolean variable with value reference %u", vr[i]);
            return fmi2Error;
        }
        if (!parameter_settable(inst, "fmi2SetBoolean", NFMU_VARS[vr[i]].name)) return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        const NfmuVar *b = &NFMU_VARS[vr[i]];
        if (b->kind == BK_LINEAR) inst->d.linear = value[i] ? 1 : 0;
        else inst->d.p[b->index] = value[i] ? 1.0 : 0.0;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    size_t i;
    ENTER("fmi2GetString", MODE_ANY);
    if (!check_vr_args(inst, "fmi2GetString", vr, nvr, value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi2ValueReference)NFMU_NVR || NFMU_VARS[vr[i]].type != T_STRING) {
            log_error(inst, "fmi2GetString: no String variable with value reference %u", vr[i]);
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) value[i] = inst->d.s[NFMU_VARS[vr[i]].index];
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    size_t i;
    ENTER("fmi2SetString", MODE_ANY);
    if (!check_vr_args(inst, "fmi2SetString", vr, nvr, value)) return fmi2Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi2ValueReference)NFMU_NVR || NFMU_VARS[vr[i]].type != T_STRING) {
            log_error(inst, "fmi2SetString: no String variable with value reference %u", vr[i]);
            return fmi2Error;
        }
        if (!parameter_settable(inst, "fmi2SetString", NFMU_VARS[vr[i]].name)) return fmi2Error;
        if (value[i] == NULL || strlen(value[i]) >= NFMU_STRLEN) {
            log_error(inst, "fmi2SetString: '%s' must be a string of at most %d characters", NFMU_VARS[vr[i]].name,
                      NFMU_STRLEN - 1);
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) strcpy(inst->d.s[NFMU_VARS[vr[i]].index], value[i]);
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    ENTER("fmi2GetInteger", MODE_ANY);
    if (!check_vr_args(inst, "fmi2GetInteger", vr, nvr, value)) return fmi2Error;
    if (nvr > 0) {
        log_error(inst, "fmi2GetInteger: this FMU has no Integer variables (got value reference %u)", vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    ENTER("fmi2SetInteger", MODE_ANY);
    if (!check_vr_args(inst, "fmi2SetInteger", vr, nvr, value)) return fmi2Error;
    if (nvr > 0) {
        log_error(inst, "fmi2SetInteger: this FMU has no Integer variables (got value reference %u)", vr[0]);
        return fmi2Error;
    }
    return fmi2OK;
}

/* ---- FMU state ---------------------------------------------------------------------------- */
static fmi2Status store_snapshot(NfmuInstance *inst, const char *fname, fmi2FMUstate *FMUstate)
{
    Snapshot *snap;
    int fresh = 0;
    if (FMUstate == NULL) {
        log_error(inst, "%s: FMUstate pointer must not be NULL", fname);
        return fmi2Error;
    }
    if (*FMUstate != NULL) {
        snap = as_snapshot(*FMUstate); /* reuse the importer's snapshot, as FMI 2.0 allows */
        if (snap == NULL) {
            log_error(inst, "%s: *FMUstate is neither NULL nor a state of this FMU", fname);
            return fmi2Error;
        }
    } else {
        snap = new_snapshot(inst);
        fresh = 1;
    }
    if (snap == NULL || !fill_snapshot(inst, snap, &inst->d, inst->line.t, inst->line.v, 1)) {
        if (snap && fresh) free_snapshot(inst, snap);
        log_error(inst, "%s: out of memory", fname);
        return fmi2Error;
    }
    *FMUstate = snap;
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ENTER("fmi2GetFMUstate", MODE_ANY);
    return store_snapshot(inst, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Snapshot *snap;
    ENTER("fmi2SetFMUstate", MODE_ANY);
    snap = as_snapshot(FMUstate);
    if (snap == NULL) {
        log_error(inst, "fmi2SetFMUstate: FMUstate is NULL or not a state of this FMU");
        return fmi2Error;
    }
    if (snap->d.kind != inst->d.kind) {
        log_error(inst, "fmi2SetFMUstate: the state was taken from a %s instance, this one is %s",
                  snap->d.kind == KIND_ME ? "Model Exchange" : "Co-Simulation",
                  inst->d.kind == KIND_ME ? "Model Exchange" : "Co-Simulation");
        return fmi2Error;
    }
    if (!restore_snapshot(inst, snap)) {
        log_error(inst, "fmi2SetFMUstate: out of memory");
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Snapshot *snap;
    ENTER("fmi2FreeFMUstate", MODE_ANY);
    if (FMUstate == NULL) {
        log_error(inst, "fmi2FreeFMUstate: FMUstate pointer must not be NULL");
        return fmi2Error;
    }
    if (*FMUstate == NULL) return fmi2OK;
    snap = as_snapshot(*FMUstate);
    if (snap == NULL) {
        log_error(inst, "fmi2FreeFMUstate: *FMUstate is not a state of this FMU (already freed?)");
        return fmi2Error;
    }
    free_snapshot(inst, snap);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    Snapshot *snap;
    ENTER("fmi2SerializedFMUstateSize", MODE_ANY);
    snap = as_snapshot(FMUstate);
    if (snap == NULL) {
        log_error(inst, "fmi2SerializedFMUstateSize: FMUstate is NULL or not a state of this FMU");
        return fmi2Error;
    }
    if (size == NULL) {
        log_error(inst, "fmi2SerializedFMUstateSize: size pointer must not be NULL");
        return fmi2Error;
    }
    *size = serial_size(snap);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    Snapshot *snap;
    ENTER("fmi2SerializeFMUstate", MODE_ANY);
    snap = as_snapshot(FMUstate);
    if (snap == NULL) {
        log_error(inst, "fmi2SerializeFMUstate: FMUstate is NULL or not a state of this FMU");
        return fmi2Error;
    }
    if (serializedState == NULL || size != serial_size(snap)) {
        log_error(inst, "fmi2SerializeFMUstate: expected a buffer of %lu bytes, got %lu bytes at %p",
                  (unsigned long)serial_size(snap), (unsigned long)size, (void *)serializedState);
        return fmi2Error;
    }
    serialize(snap, (unsigned char *)serializedState);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    Snapshot *snap;
    int rc, fresh = 0;
    ENTER("fmi2DeSerializeFMUstate", MODE_ANY);
    if (serializedState == NULL || FMUstate == NULL) {
        log_error(inst, "fmi2DeSerializeFMUstate: serializedState and FMUstate must not be NULL");
        return fmi2Error;
    }
    if (*FMUstate != NULL) {
        snap = as_snapshot(*FMUstate);
        if (snap == NULL) {
            log_error(inst, "fmi2DeSerializeFMUstate: *FMUstate is neither NULL nor a state of this FMU");
            return fmi2Error;
        }
    } else {
        snap = new_snapshot(inst);
        fresh = 1;
        if (snap == NULL) {
            log_error(inst, "fmi2DeSerializeFMUstate: out of memory");
            return fmi2Error;
        }
    }
    rc = deserialize(inst, (const unsigned char *)serializedState, size, snap);
    if (rc != 0) {
        if (fresh) free_snapshot(inst, snap);
        log_error(inst, "fmi2DeSerializeFMUstate: %s",
                  rc == 1 ? "the data was not serialised by this FMU (wrong size, tag or GUID)"
                          : (rc == 2 ? "the serialised state is corrupt (non-finite values or invalid mode)"
                                     : "out of memory"));
        return fmi2Error;
    }
    *FMUstate = snap;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    ENTER("fmi2GetDirectionalDerivative", MODE_ANY);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    log_error(inst, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
    return fmi2Error;
}

/* ---- Co-Simulation ------------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    ENTER("fmi2SetRealInputDerivatives", MODE_ANY);
    (void)vr; (void)nvr; (void)order; (void)value;
    log_error(inst, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    ENTER("fmi2GetRealOutputDerivatives", MODE_ANY);
    (void)vr; (void)nvr; (void)order; (void)value;
    log_error(inst, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    const double tc = currentCommunicationPoint, h = communicationStepSize;
    double slack;
    ENTER("fmi2DoStep", MODE_STEP_COMPLETE | MODE_EVENT | MODE_CONTINUOUS);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst->d.kind != KIND_CS) {
        log_error(inst, "fmi2DoStep: this instance was created for Model Exchange (fmuType = fmi2ModelExchange); "
                        "the importer integrates it");
        return fmi2Error;
    }
    if (!isfinite(tc)) {
        log_error(inst, "fmi2DoStep: currentCommunicationPoint must be finite, got %g s", tc);
        return fmi2Error;
    }
    if (!isfinite(h) || !(h > 0.0)) {
        log_error(inst, "fmi2DoStep: communicationStepSize must be finite and > 0 s, got %g s", h);
        return fmi2Error;
    }
    slack = NFMU_TIME_SLACK * fmax(1.0, fabs(inst->d.time));
    if (fabs(tc - inst->d.time) > slack) {
        log_error(inst, "fmi2DoStep: currentCommunicationPoint must be the current time %.17g s, got %.17g s",
                  inst->d.time, tc);
        return fmi2Error;
    }
    if (inst->d.stop_defined && tc + h > inst->d.stop_time + NFMU_TIME_SLACK * fmax(1.0, fabs(inst->d.stop_time))) {
        log_error(inst, "fmi2DoStep: step to %.17g s goes beyond the stop time %.17g s set in fmi2SetupExperiment",
                  tc + h, inst->d.stop_time);
        return fmi2Error;
    }
    return do_step(inst, "fmi2DoStep", tc, h) ? fmi2OK : fmi2Error;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    ENTER("fmi2CancelStep", MODE_ANY);
    log_error(inst, "fmi2CancelStep: this FMU never runs asynchronously (canRunAsynchronuously=false)");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    ENTER("fmi2GetStatus", MODE_ANY);
    (void)value;
    log_error(inst, "fmi2GetStatus: status kind %d is not available (no asynchronous steps)", (int)s);
    return fmi2Error;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    ENTER("fmi2GetRealStatus", MODE_ANY);
    if (value == NULL || s != fmi2LastSuccessfulTime) {
        log_error(inst, "fmi2GetRealStatus: only fmi2LastSuccessfulTime with a non-NULL value pointer is supported");
        return fmi2Error;
    }
    *value = inst->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    ENTER("fmi2GetIntegerStatus", MODE_ANY);
    (void)value;
    log_error(inst, "fmi2GetIntegerStatus: status kind %d is not available", (int)s);
    return fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    ENTER("fmi2GetBooleanStatus", MODE_ANY);
    if (value == NULL || s != fmi2Terminated) {
        log_error(inst, "fmi2GetBooleanStatus: only fmi2Terminated with a non-NULL value pointer is supported");
        return fmi2Error;
    }
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    ENTER("fmi2GetStringStatus", MODE_ANY);
    (void)value;
    log_error(inst, "fmi2GetStringStatus: status kind %d is not available", (int)s);
    return fmi2Error;
}

/* ---- Model Exchange (no events; delay = 0 only) --------------------------------------------- */
fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    ENTER_ME("fmi2EnterEventMode", MODE_EVENT | MODE_CONTINUOUS);
    inst->d.mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    ENTER_ME("fmi2NewDiscreteStates", MODE_EVENT);
    if (eventInfo == NULL) {
        log_error(inst, "fmi2NewDiscreteStates: eventInfo must not be NULL");
        return fmi2Error;
    }
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    ENTER_ME("fmi2EnterContinuousTimeMode", MODE_EVENT);
    inst->d.mode = MODE_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    ENTER_ME("fmi2CompletedIntegratorStep", MODE_CONTINUOUS);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (enterEventMode == NULL || terminateSimulation == NULL) {
        log_error(inst, "fmi2CompletedIntegratorStep: enterEventMode and terminateSimulation must not be NULL");
        return fmi2Error;
    }
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    ENTER_ME("fmi2SetTime", MODE_INSTANTIATED | MODE_INIT | MODE_EVENT | MODE_CONTINUOUS);
    if (!isfinite(time)) {
        log_error(inst, "fmi2SetTime: time must be finite, got %g s", time);
        return fmi2Error;
    }
    inst->d.time = time;
    return fmi2OK;
}

static int check_nx(const NfmuInstance *inst, const char *fname, const void *array, size_t nx)
{
    if (nx != (size_t)NFMU_NX) {
        log_error(inst, "%s: nx must be the number of continuous states, %d, got %lu", fname, NFMU_NX,
                  (unsigned long)nx);
        return 0;
    }
    if (nx > 0 && array == NULL) {
        log_error(inst, "%s: the array must not be NULL", fname);
        return 0;
    }
    return 1;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    size_t i;
    ENTER_ME("fmi2SetContinuousStates", MODE_CONTINUOUS);
    if (!check_nx(inst, "fmi2SetContinuousStates", x, nx)) return fmi2Error;
    for (i = 0; i < nx; i++) {
        if (!isfinite(x[i])) {
            log_error(inst, "fmi2SetContinuousStates: state '%s' must be finite, got %g", state_name((int)i), x[i]);
            return fmi2Error;
        }
    }
    for (i = 0; i < nx; i++) inst->d.x[i] = x[i];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    double dx[NFMU_A(NFMU_NX)];
    size_t i;
    ENTER_ME("fmi2GetDerivatives", MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_TERMINATED);
    if (!check_nx(inst, "fmi2GetDerivatives", derivatives, nx)) return fmi2Error;
    if (inst->d.mode == MODE_INIT) {
        double x0[NFMU_A(NFMU_NX)], y0[NFMU_A(NFMU_NY)];
        int code;
        if (!configure(inst, "fmi2GetDerivatives", x0, y0)) return fmi2Error;
        code = NFMU_DERIVATIVES(inst->d.time, x0, inst->d.u, inst->d.p, dx);
        if (code != 0) {
            log_error(inst, "fmi2GetDerivatives: %s", NFMU_ERROR_MESSAGE(code));
            return fmi2Error;
        }
    } else if (!current_derivatives(inst, "fmi2GetDerivatives", dx)) {
        return fmi2Error;
    }
    for (i = 0; i < nx; i++) derivatives[i] = dx[i];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    ENTER_ME("fmi2GetEventIndicators", MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_TERMINATED);
    (void)eventIndicators;
    if (ni != 0) {
        log_error(inst, "fmi2GetEventIndicators: this FMU has no event indicators, got ni = %lu", (unsigned long)ni);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    size_t i;
    double x0[NFMU_A(NFMU_NX)], y0[NFMU_A(NFMU_NY)];
    ENTER_ME("fmi2GetContinuousStates", MODE_INIT | MODE_EVENT | MODE_CONTINUOUS | MODE_TERMINATED);
    if (!check_nx(inst, "fmi2GetContinuousStates", x, nx)) return fmi2Error;
    if (!values_now(inst, "fmi2GetContinuousStates", x0, y0)) return fmi2Error;
    for (i = 0; i < nx; i++) x[i] = x0[i];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    size_t i;
    ENTER_ME("fmi2GetNominalsOfContinuousStates", MODE_ANY);
    if (!check_nx(inst, "fmi2GetNominalsOfContinuousStates", x_nominal, nx)) return fmi2Error;
    for (i = 0; i < nx; i++) x_nominal[i] = NFMU_X_NOMINAL[i];
    return fmi2OK;
}

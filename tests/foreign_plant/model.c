/* A 4-DOF AUV plant written as an outside tool would: Modelica-style names
 * (eta[1..4], nu[1..3], cmd[1..4], hull.*, thrusters.*), Model Exchange, C.
 * The dynamics are those of Zhu, Hua and Sun (2014), eqs (1), (4)-(10): the same
 * equations as the project's own plant (src/auv/plant.py), coded independently here.
 * Built on the framework of the Modelica Reference FMUs (framework/, BSD-2-Clause).
 * Value references and start values come from variables.h, which build.py writes
 * from its one table of variables. */
#include <math.h>
#include "config.h"
#include "model.h"

#define V(vr) (comp->modelData.real[(vr)])

Status setStartValues(ModelInstance *comp) {
    ASSERT_NOT_NULL2(comp);
    for (int i = 0; i < N_REAL; i++) {
        comp->modelData.real[i] = REAL_START[i];
    }
    M(saturate) = SATURATE_START;
    comp->isDirtyValues = true;
    return OK;
}

Status calculateValues(ModelInstance *comp) {
    ASSERT_NOT_NULL2(comp);
    if (comp->state == Instantiated || comp->state == InitializationMode) {
        /* the states start at their parameters (initial="calculated") */
        for (int i = 0; i < 4; i++) V(vr_eta_1 + i) = V(vr_eta_start_1 + i);
        for (int i = 0; i < 3; i++) V(vr_nu_1 + i) = V(vr_nu_start_1 + i);
    }
    double T[4];
    for (int i = 0; i < 4; i++) {
        T[i] = V(vr_cmd_1 + i);
        if (M(saturate)) T[i] = T[i] > 1.0 ? 1.0 : (T[i] < -1.0 ? -1.0 : T[i]);
    }
    const double K = V(vr_thrusters_K), arm = V(vr_thrusters_arm), Tmax = V(vr_thrusters_Tmax);
    const double force = 2.0 * K * Tmax, moment = 2.0 * K * arm * Tmax;
    const double tau[3] = {
        force * (0.5 * (T[0] + T[1])) + V(vr_tau_ext_1),
        force * (0.5 * (T[2] + T[3])) + V(vr_tau_ext_2),
        moment * (0.5 * (T[0] - T[1])) + V(vr_tau_ext_3),
    };
    const double psi = V(vr_eta_4);
    const double u = V(vr_nu_1), w = V(vr_nu_2), r = V(vr_nu_3);
    V(vr_der_eta_1) = u * cos(psi);
    V(vr_der_eta_2) = u * sin(psi);
    V(vr_der_eta_3) = w;
    V(vr_der_eta_4) = r;
    for (int i = 0; i < 3; i++) {
        const double q = V(vr_nu_1 + i);
        const double drag = V(vr_hull_D_1 + i) * q + V(vr_hull_Dq_1 + i) * q * fabs(q);
        V(vr_der_nu_1 + i) = (tau[i] - drag) / V(vr_hull_M_1 + i);
    }
    comp->isDirtyValues = false;
    return OK;
}

Status getFloat64(ModelInstance *comp, ValueReference vr, double values[], size_t nValues,
                  size_t *index) {
    ASSERT_NOT_NULL2(comp);
    ASSERT_NOT_NULL2(values);
    ASSERT_NOT_NULL2(index);
    calculateValues(comp);
    if (vr < N_REAL) {
        ASSERT_NVALUES(1);
        values[(*index)++] = V(vr);
        return OK;
    }
    logError(comp, "Get Float64 is not allowed for value reference %u.", vr);
    return Error;
}

Status setFloat64(ModelInstance *comp, ValueReference vr, const double values[], size_t nValues,
                  size_t *index) {
    ASSERT_NOT_NULL2(comp);
    ASSERT_NOT_NULL2(values);
    ASSERT_NOT_NULL2(index);
    if (vr >= vr_cmd_1 && vr <= vr_tau_ext_3) { /* inputs: in any mode that allows a set */
    } else if (vr >= vr_eta_start_1 && vr < N_REAL) {
        if (comp->state != Instantiated && comp->state != InitializationMode) {
            logError(comp, "Parameter %u can only be set before initialization ends.", vr);
            return Error;
        }
    } else {
        logError(comp, "Set Float64 is not allowed for value reference %u.", vr);
        return Error;
    }
    ASSERT_NVALUES(1);
    V(vr) = values[(*index)++];
    comp->isDirtyValues = true;
    return OK;
}

Status getBoolean(ModelInstance *comp, ValueReference vr, bool values[], size_t nValues,
                  size_t *index) {
    ASSERT_NOT_NULL2(comp);
    if (vr != vr_thrusters_saturate) {
        logError(comp, "Get Boolean is not allowed for value reference %u.", vr);
        return Error;
    }
    ASSERT_NVALUES(1);
    values[(*index)++] = M(saturate);
    return OK;
}

Status setBoolean(ModelInstance *comp, ValueReference vr, const bool values[], size_t nValues,
                  size_t *index) {
    ASSERT_NOT_NULL2(comp);
    if (vr != vr_thrusters_saturate ||
        (comp->state != Instantiated && comp->state != InitializationMode)) {
        logError(comp, "Set Boolean is not allowed for value reference %u here.", vr);
        return Error;
    }
    ASSERT_NVALUES(1);
    M(saturate) = values[(*index)++];
    comp->isDirtyValues = true;
    return OK;
}

size_t getNumberOfContinuousStates(ModelInstance *comp) {
    UNUSED(comp);
    return MAX_CONTINUOUS_STATES;
}

Status getContinuousStates(ModelInstance *comp, double x[], size_t nx) {
    ASSERT_NOT_NULL2(comp);
    ASSERT_SIZE_T(nx, MAX_CONTINUOUS_STATES);
    calculateValues(comp);
    for (int i = 0; i < 4; i++) x[i] = V(vr_eta_1 + i);
    for (int i = 0; i < 3; i++) x[4 + i] = V(vr_nu_1 + i);
    return OK;
}

Status setContinuousStates(ModelInstance *comp, const double x[], size_t nx) {
    ASSERT_NOT_NULL2(comp);
    ASSERT_SIZE_T(nx, MAX_CONTINUOUS_STATES);
    for (int i = 0; i < 4; i++) V(vr_eta_1 + i) = x[i];
    for (int i = 0; i < 3; i++) V(vr_nu_1 + i) = x[4 + i];
    comp->isDirtyValues = true;
    return OK;
}

Status getNominalsOfContinuousStates(ModelInstance *comp, double nominals[], size_t nx) {
    ASSERT_NOT_NULL2(comp);
    ASSERT_SIZE_T(nx, MAX_CONTINUOUS_STATES);
    for (size_t i = 0; i < nx; i++) nominals[i] = 1.0;
    return OK;
}

Status getDerivatives(ModelInstance *comp, double dx[], size_t nx) {
    ASSERT_NOT_NULL2(comp);
    ASSERT_SIZE_T(nx, MAX_CONTINUOUS_STATES);
    calculateValues(comp);
    for (int i = 0; i < 4; i++) dx[i] = V(vr_der_eta_1 + i);
    for (int i = 0; i < 3; i++) dx[4 + i] = V(vr_der_nu_1 + i);
    return OK;
}

Status eventUpdate(ModelInstance *comp) {
    ASSERT_NOT_NULL2(comp);
    comp->valuesOfContinuousStatesChanged = false;
    comp->nominalsOfContinuousStatesChanged = false;
    comp->terminateSimulation = false;
    comp->nextEventTimeDefined = false;
    return OK;
}

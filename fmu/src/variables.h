/*
 * variables.h -- what the FMI glue (fmi2_cs.c, fmi3_cs.c) knows of each variable:
 * name, unit, kind, type and the domain its value must lie in, indexed by value
 * reference (config.h). Shared by both glues, so a variable's checks are written once.
 */
#ifndef CRANE_VARIABLES_H
#define CRANE_VARIABLES_H

#include "config.h"


typedef enum { KIND_PARAMETER, KIND_INPUT, KIND_OUTPUT } VarKind;
typedef enum { TYPE_REAL, TYPE_INTEGER } VarType;
typedef enum { DOMAIN_ANY, DOMAIN_POSITIVE, DOMAIN_NONNEGATIVE, DOMAIN_CORIOLIS } VarDomain;

typedef struct {
    const char *name;
    const char *unit;
    VarKind kind;
    VarType type;
    VarDomain domain;
} VarInfo;

/* Indexed by value reference. Domains: det of eq. (25) needs M, m, l > 0;
   tanh(v / v_eps) needs v_eps > 0; friction must dissipate, so >= 0. */
static const VarInfo VARS[vr_count] = {
    [vr_M] = {"M", "kg", KIND_PARAMETER, TYPE_REAL, DOMAIN_POSITIVE},
    [vr_l] = {"l", "m", KIND_PARAMETER, TYPE_REAL, DOMAIN_POSITIVE},
    [vr_g0] = {"g0", "m/s2", KIND_PARAMETER, TYPE_REAL, DOMAIN_NONNEGATIVE},
    [vr_B_x] = {"B_x", "N.s/m", KIND_PARAMETER, TYPE_REAL, DOMAIN_NONNEGATIVE},
    [vr_B_phi] = {"B_phi", "N.m.s/rad", KIND_PARAMETER, TYPE_REAL, DOMAIN_NONNEGATIVE},
    [vr_P_x] = {"P_x", "N", KIND_PARAMETER, TYPE_REAL, DOMAIN_NONNEGATIVE},
    [vr_P_phi] = {"P_phi", "N.m", KIND_PARAMETER, TYPE_REAL, DOMAIN_NONNEGATIVE},
    [vr_v_eps] = {"v_eps", "m/s or rad/s", KIND_PARAMETER, TYPE_REAL, DOMAIN_POSITIVE},
    [vr_coriolis_form] = {"coriolis_form", "", KIND_PARAMETER, TYPE_INTEGER, DOMAIN_CORIOLIS},
    [vr_h_max] = {"h_max", "s", KIND_PARAMETER, TYPE_REAL, DOMAIN_POSITIVE},
    [vr_x0] = {"x0", "m", KIND_PARAMETER, TYPE_REAL, DOMAIN_ANY},
    [vr_phi0] = {"phi0", "rad", KIND_PARAMETER, TYPE_REAL, DOMAIN_ANY},
    [vr_x_dot0] = {"x_dot0", "m/s", KIND_PARAMETER, TYPE_REAL, DOMAIN_ANY},
    [vr_phi_dot0] = {"phi_dot0", "rad/s", KIND_PARAMETER, TYPE_REAL, DOMAIN_ANY},
    [vr_force] = {"force", "N", KIND_INPUT, TYPE_REAL, DOMAIN_ANY},
    [vr_eta_x] = {"eta_x", "N", KIND_INPUT, TYPE_REAL, DOMAIN_ANY},
    [vr_eta_phi] = {"eta_phi", "N.m", KIND_INPUT, TYPE_REAL, DOMAIN_ANY},
    [vr_payload_mass] = {"payload_mass", "kg", KIND_INPUT, TYPE_REAL, DOMAIN_POSITIVE},
    [vr_x] = {"x", "m", KIND_OUTPUT, TYPE_REAL, DOMAIN_ANY},
    [vr_phi] = {"phi", "rad", KIND_OUTPUT, TYPE_REAL, DOMAIN_ANY},
    [vr_x_dot] = {"x_dot", "m/s", KIND_OUTPUT, TYPE_REAL, DOMAIN_ANY},
    [vr_phi_dot] = {"phi_dot", "rad/s", KIND_OUTPUT, TYPE_REAL, DOMAIN_ANY},
};

#endif /* CRANE_VARIABLES_H */

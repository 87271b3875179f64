/*
 * config.h -- identity of the gantry-crane plant FMU and its value references.
 *
 * This is the one place where value references are defined. They must agree with
 * fmu/modelDescription.xml (tests/test_fmu.py checks both ways). A value reference
 * is the variable's position in <ModelVariables> minus one, so the XML index used in
 * <ModelStructure> is always vr + 1.
 */
#ifndef CRANE_CONFIG_H
#define CRANE_CONFIG_H

#define MODEL_IDENTIFIER "crane"

/* Fixed guid of fmu/modelDescription.xml; fmi2Instantiate rejects any other. */
#define INSTANTIATION_TOKEN "{dadc1363-c584-420f-bc90-641bad2cf032}"

typedef enum {
    /* parameters: causality="parameter", variability="fixed" (settable until
       fmi2ExitInitializationMode) */
    vr_M = 0,           /* trolley mass M [kg]                                  */
    vr_l = 1,           /* rope length l [m]                                    */
    vr_g0 = 2,          /* gravitational acceleration g0 [m/s2]                 */
    vr_B_x = 3,         /* trolley viscous friction B_x [N.s/m]                 */
    vr_B_phi = 4,       /* sway viscous friction B_phi [N.m.s/rad]              */
    vr_P_x = 5,         /* trolley Coulomb friction P_x [N]                     */
    vr_P_phi = 6,       /* sway Coulomb friction P_phi [N.m]                    */
    vr_v_eps = 7,       /* tanh scale of sign(.) [m/s for x_dot, rad/s for phi_dot] */
    vr_coriolis_form = 8, /* Integer: 0 Lagrangian, 1 as printed in eq. (25)    */
    vr_h_max = 9,       /* largest RK4 substep [s]                              */
    vr_x0 = 10,         /* initial trolley position [m]                         */
    vr_phi0 = 11,       /* initial sway angle [rad]                             */
    vr_x_dot0 = 12,     /* initial trolley velocity [m/s]                       */
    vr_phi_dot0 = 13,   /* initial sway rate [rad/s]                            */

    /* inputs: causality="input", held constant over a communication step */
    vr_force = 14,        /* trolley driving force u = F_x [N]                  */
    vr_eta_x = 15,        /* disturbance on the trolley row eta_x [N]           */
    vr_eta_phi = 16,      /* disturbance on the sway row eta_phi [N.m]          */
    vr_payload_mass = 17, /* payload mass m [kg]                                */

    /* outputs: causality="output", the state at the last communication point */
    vr_x = 18,          /* trolley position [m]                                 */
    vr_phi = 19,        /* sway angle [rad]                                     */
    vr_x_dot = 20,      /* trolley velocity [m/s]                               */
    vr_phi_dot = 21,    /* sway rate [rad/s]                                    */

    vr_count = 22
} ValueReference;

/* FMI 3.0 only: the independent variable time [s] (fmu/fmi3/modelDescription.xml). */
#define VR_TIME 22

#endif /* CRANE_CONFIG_H */

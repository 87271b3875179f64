"""The crane as the drive steps it: the FMU with what drives it from one SYNC to the next,
the force in effect and the disturbances and payload, the actuator that turns the servo's
target into that force (``put_into_effect``) and the sensors that measure the crane, held
together so the node keeps one object for the plant side of a cycle."""

from __future__ import annotations

from hil.canopen.cia402 import State
from hil.config.scenario import Scenario
from hil.plant.effects import Actuator, SensorNoise, clip
from hil.plant.fmu import open_plant

BRAKING = (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE, State.FAULT)


class Crane:
    """``applied_n``: the force in effect until the next SYNC [N]; ``inputs``: (eta_x [N],
    eta_phi [N m], payload [kg]) in effect until the next SYNC, taken by ``take_inputs``;
    ``actuator``: the drive's force loop (the MIL run's, as in its loop); ``noise``: what
    the sensors add to x and phi (``noise.measured``); ``reaction_n``: the force of a drive
    that applies no target (``drive.fault_reaction``)."""

    def __init__(self, scenario: Scenario, fmu_path):
        # the project's crane (FMI 2.0 or 3.0) or the user's FMU, checked (hil.plant)
        self.plant = open_plant(scenario, fmu_path)
        # the MIL run makes the same signals from the same scenario: bit for bit equal
        self._signals = (*scenario.disturbance_signals(), scenario.payload)
        self.applied_n = 0.0
        self.inputs = (0.0, 0.0, scenario.payload(0.0))
        period = scenario.period_s
        self.noise = SensorNoise.of(scenario.sensors.noise, period, scenario.n_cycles)
        self.actuator = Actuator.of(scenario.drive.actuator, period)
        self._drive = scenario.drive  # the fault reaction and its brake gain

    def step(self, dt_s: float) -> None:
        ex, ep, m = self.inputs
        self.plant.step(dt_s, self.applied_n, ex, ep, m)

    def take_inputs(self, t_s: float) -> None:
        """The disturbances and the payload at plant time ``t_s``, until the next SYNC."""
        eta_x, eta_phi, payload = self._signals
        self.inputs = (eta_x(t_s), eta_phi(t_s), payload(t_s))

    def put_into_effect(self, servo, n_per_permille: float, x_dot: float) -> None:
        """The force in effect until the next SYNC: the servo's target in effect, clipped to
        its max torque 0x6072 (as the MIL run: clip(quantised)), through the actuator, while
        the servo applies force; else the fault reaction's (the actuator back at rest, the
        targets held dropped: enabled again, none from before)."""
        if servo.force_enabled:
            self.applied_n = self.actuator.apply(
                clip(servo.target_in_effect() * n_per_permille,
                     servo.max_permille * n_per_permille))
        else:
            self.actuator.reset()
            self.applied_n = self.reaction_n(servo.sm.state, x_dot)
            servo.forget_targets()

    def reaction_n(self, state: State, x_dot: float) -> float:
        """The force of a drive in ``state`` that applies no target [N]: ``brake`` (-gain
        x_dot, clipped to the force limit) in a quick stop or a fault's reaction, else 0."""
        d = self._drive
        if d.fault_reaction == "brake" and state in BRAKING:
            return clip(-d.brake_gain_n_s_per_m * x_dot, d.force_limit_n)
        return 0.0

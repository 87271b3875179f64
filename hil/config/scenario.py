"""A scenario file: the plant, the payload, disturbances, reference, controller and drive.

Defaults are the paper's (Sec. IV); see configs/*.yaml and docs/config.md.

A scenario is also checked against what a run of it would hold in memory (``memory_problems``):
a run longer than ``MAX_DURATION_S``, or one whose disturbance grid (every run) or MIL rows (a
MIL run) would take more than ``MEMORY_LIMIT_BYTES``, is rejected before anything runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from controller.params import ControllerParams, nested, rule
from controller.reference import PROFILES
from hil.config.faults import FAULT_KINDS
from hil.config.loader import load_yaml, read_yaml, variant, variant_list
from hil.plant.disturbance import DisturbanceChannel, DisturbanceSignal, PayloadSchedule


MAX_DURATION_S = 24 * 3600.0
MEMORY_LIMIT_BYTES = 2 << 30  # 2 GiB, for what one process of a run holds in memory
# Measured with tracemalloc (peak per cycle, the paper scenarios at 1 kHz; tests/test_limits.py
# checks both): each disturbance channel holds its noise grid as an array and a list of floats,
# 40 B a point, in every run (the drive node and the MIL run); a MIL run keeps every cycle as
# Python tuples, the law's samples and the tables built from them: 2.6 kB a cycle with the
# AFSMC, 1.3 kB with the SMC. Both rounded up.
GRID_BYTES_PER_POINT = 48
DISTURBANCE_CHANNELS = 2  # eta_x, eta_phi
NOISE_CHANNELS = 2  # sensors.noise on: its position and angle grids, held as the disturbances'
MIL_BYTES_PER_CYCLE = 3 << 10
# Upper bounds of the counts a user sets. A drive's dead time is a cycle or two; 1000 cycles
# (1 s at 1 kHz) is far beyond any drive, and a delay line that long is still cheap (10^7
# stalled the end of a run). A watchdog of 10^4 cycles (10 s at 1 kHz) no longer watches.
MAX_DELAY_CYCLES = 1000
MAX_WATCHDOG_CYCLES = 10_000
MAX_POLL_S = 0.01  # a poll longer than 10 ms is a busy CPU, not a faster wake-up
MAX_SEED = 2**32 - 1  # numpy's generators take a seed of 0 .. 2^32 - 1


def upper_bound_problems(bounds: dict[str, tuple[int, int]]) -> list[str]:
    """``name (=value) must be <= bound`` for each (value, bound) of ``bounds`` above it."""
    return [f"{name} (={value}) must be <= {bound}"
            for name, (value, bound) in bounds.items() if value > bound]


@dataclass(frozen=True)
class RunParams:
    duration_s: float = rule(">", 0, default=10.0)
    # Metrics "after settling" look at t >= settle_time_s.
    settle_time_s: float = rule(">=", 0, default=6.0)

    def check(self) -> list[str]:
        if self.duration_s > MAX_DURATION_S:
            return [f"duration_s (={self.duration_s:g}) must be <= {MAX_DURATION_S:g} (24 h)"]
        return []


@dataclass(frozen=True)
class MetricsParams:
    """What the honest metrics of a summary look at (``hil.rundir.metrics.honest_metrics``).

    startup_s: the window after t = 0 that the "after start-up" figures leave out: sigma(0)
    asks for kilonewtons (docs/paper.md) and the drive clips the first cycles at its limit,
    so a peak force over the whole run always reads the limit. The bands: a run has settled
    in position (sway) from the first time after which |x - x_ref| (|phi|) stays within its
    band. The bounds: a state beyond them means the loop is lost (``diverged``).
    """

    startup_s: float = rule(">=", 0, default=1.0)
    position_band_m: float = rule(">", 0, default=0.01)
    sway_band_rad: float = rule(">", 0, default=0.01)
    diverged_error_m: float = rule(">", 0, default=10.0)
    diverged_sway_rad: float = rule(">", 0, default=math.pi / 2)


@dataclass(frozen=True)
class PlantParams:
    """The plant: the project's crane FMU and its parameters (eq. 25; names map to FMU
    variables in ``fmu_start_values``), or a plant FMU of your own.

    ``fmi_version``: 2 or 3, the standard of the project's crane FMU. ``fmu``: the path of
    your own FMU (FMI 2.0 or 3.0 co-simulation; relative to the working
    directory); then ``variables`` maps the bench's roles (``hil.plant.roles``: force,
    eta_x, eta_phi, payload_mass in; x, phi, x_dot, phi_dot out) to its variable names,
    ``start_values`` sets its parameters by its own names, and the crane's parameters below
    are not used. The FMU is checked when a run opens it (``hil.plant.check``).
    """

    M_kg: float = rule(">", 0, default=2.70)
    l_m: float = rule(">", 0, default=0.795)
    g0_m_per_s2: float = rule(">", 0, default=9.8065)
    B_x_n_s_per_m: float = rule(">=", 0, default=0.17)
    B_phi_n_m_s_per_rad: float = rule(">=", 0, default=0.04)
    P_x_n: float = rule(">=", 0, default=0.90)
    P_phi_n_m: float = rule(">=", 0, default=0.45)
    v_eps: float = rule(">", 0, default=1e-3)
    coriolis_form: str = rule("in", ("lagrangian", "printed"), default="lagrangian")
    h_max_s: float = rule(">", 0, default=1e-4)
    x0_m: float = 0.0
    phi0_rad: float = 0.2
    x_dot0_m_per_s: float = 0.0
    phi_dot0_rad_per_s: float = 0.0
    # the project's crane as an FMI 2.0 or an FMI 3.0 FMU (the same model.c: equal results)
    fmi_version: int = rule("in", (2, 3), default=2)
    fmu: str = ""
    variables: dict[str, str] = field(default_factory=dict)
    start_values: dict[str, float] = field(default_factory=dict)

    def check(self) -> list[str]:
        if not self.fmu and (self.variables or self.start_values):
            return ["variables and start_values name the variables of your own FMU: "
                    "give its path as plant.fmu"]
        return []

    def fmu_start_values(self) -> dict[str, float | int]:
        return {
            "M": self.M_kg, "l": self.l_m, "g0": self.g0_m_per_s2,
            "B_x": self.B_x_n_s_per_m, "B_phi": self.B_phi_n_m_s_per_rad,
            "P_x": self.P_x_n, "P_phi": self.P_phi_n_m, "v_eps": self.v_eps,
            "coriolis_form": 0 if self.coriolis_form == "lagrangian" else 1,
            "h_max": self.h_max_s, "x0": self.x0_m, "phi0": self.phi0_rad,
            "x_dot0": self.x_dot0_m_per_s, "phi_dot0": self.phi_dot0_rad_per_s,
        }


@dataclass(frozen=True)
class DisturbanceParams:
    eta_x: DisturbanceChannel = field(default_factory=lambda: DisturbanceChannel(bound=10.0))
    eta_phi: DisturbanceChannel = field(default_factory=lambda: DisturbanceChannel(bound=20.0))


@dataclass(frozen=True)
class ActuatorParams:
    """The drive's force loop (an ablation, off by default: the paper's ideal actuator):
    a first-order lag of ``lag_s`` and a rate limit on the applied force, after the clip to
    the force limit (``hil.plant.effects.Actuator``); 0 leaves each out."""

    lag_s: float = rule(">=", 0, default=0.0)
    rate_limit_n_per_s: float = rule(">=", 0, default=0.0)


@dataclass(frozen=True)
class SensorNoiseParams:
    """Noise on the measured position and angle, added before the encoders quantise
    (``hil.plant.effects.SensorNoise``): white, or band-limited with ``bandwidth_hz`` > 0;
    from ``seed``. A std of 0 (the default) leaves that channel exact."""

    position_std_m: float = rule(">=", 0, default=0.0)
    angle_std_rad: float = rule(">=", 0, default=0.0)
    bandwidth_hz: float = rule(">=", 0, default=0.0)
    seed: int = 0


@dataclass(frozen=True)
class SensorParams:
    """What the controller measures. ``ideal_measurement`` (MIL only): the law reads the
    plant's x and phi as they are (no quantisation, no noise) and its command acts at once
    and exactly (no delay, no force quantisation; still clipped to the force limit): the
    paper's continuous-time loop, to tell what the bench's sampling costs."""

    ideal_measurement: bool = False
    noise: SensorNoiseParams = nested(SensorNoiseParams)

    def check(self) -> list[str]:
        n = self.noise
        if self.ideal_measurement and (n.position_std_m > 0 or n.angle_std_rad > 0):
            return ["sensors.ideal_measurement measures the true state: give no "
                    "sensors.noise with it"]
        return []


@dataclass(frozen=True)
class DriveParams:
    """What the drive and the bus do to the loop (the MIL run models the same).

    force_limit_n: the drive clips the applied force to +-limit. Default 200 N: about 40 m/s^2
    on the 4.94 kg trolley and payload, far above what the 1 m move needs (~25 N), so it
    only clips the start-up transient (sigma(0) = -2 asks for ~2.6 kN, docs/paper.md).
    The master writes it to the drive as its max torque 0x6072, in per mille of the rated
    force 0x6076. delay_cycles: the command computed at sample k acts from sample
    k + delay_cycles on (1 = a CiA 402 drive applying the target at the next SYNC; HIL: >= 1).
    The resolutions of position, angle and force are those of the objects the frames carry,
    defined in the network file's object dictionaries (``hil.canopen.od``).
    """

    force_limit_n: float = rule(">", 0, default=200.0)
    delay_cycles: int = rule(">=", 0, default=1)
    # HIL only. Watchdog: no SYNC, or no RPDO in time, for this many cycles -> fault reaction.
    watchdog_cycles: int = rule(">=", 1, default=3)
    # Lockstep time is virtual: the no-SYNC watchdog then waits this long in wall time.
    lockstep_sync_timeout_s: float = rule(">", 0, default=2.0)
    # zero_force: quick stop with F = 0; brake: the drive damps the trolley, F = -gain x_dot.
    fault_reaction: str = rule("in", ("zero_force", "brake"), default="zero_force")
    brake_gain_n_s_per_m: float = rule(">=", 0, default=50.0)
    # HIL real time: the drive polls its bus for the next SYNC instead of sleeping, from this
    # long before it is due to this long after: a sleeper's wake-up costs tens of microseconds
    # of the round trip (docs/design.md, "Polling for the next frame"); 0: it always sleeps.
    sync_poll_s: float = rule(">=", 0, default=200e-6)
    actuator: ActuatorParams = nested(ActuatorParams)

    def check(self) -> list[str]:
        problems = upper_bound_problems({
            "delay_cycles": (self.delay_cycles, MAX_DELAY_CYCLES),
            "watchdog_cycles": (self.watchdog_cycles, MAX_WATCHDOG_CYCLES)})
        if self.sync_poll_s > MAX_POLL_S:
            problems.append(f"sync_poll_s (={self.sync_poll_s}) must be <= {MAX_POLL_S}")
        return problems


@dataclass(frozen=True)
class MasterParams:
    """What the controller (the CANopen master) does when the drive fails (HIL only).

    on_fault: ``stop`` (default): Quick stop, record, end the run, outcome drive_fault;
    ``recover``: fault reset, re-enable and continue (the law's estimates restart), the
    downtime counted. watchdog_cycles: a cycle in which no valid TPDO of the drive comes
    counts; this many in a row end the run (the drive is silent: outcome node_lost), or with
    ``recover`` wait for it to come back.
    """

    on_fault: str = rule("in", ("stop", "recover"), default="stop")
    # None: from the drive's own watchdog (0x2002, 0x2003) x the network file's
    # heartbeat_multiplier, + 1 (10 for the bench's drive; hil.control.timing)
    watchdog_cycles: int | None = rule(">=", 1, default=None)
    # how long the controller waits for the TPDOs of a SYNC, as a fraction of the period
    rx_deadline_fraction: float = rule(">", 0, default=0.6)
    # lockstep, with frame faults in the scenario: the same in wall time (a TPDO they lose
    # never comes); no TPDO at all for 1 s ends the run, node_lost (hil.control.node)
    lockstep_rx_timeout_s: float = rule(">", 0, default=0.1)
    # HIL real time: how long after a SYNC the controller polls its bus for the TPDOs before
    # it sleeps until they come or the deadline (docs/design.md, "Polling for the next
    # frame"); 0: it always sleeps
    rx_poll_s: float = rule(">=", 0, default=400e-6)

    def check(self) -> list[str]:
        problems = upper_bound_problems({
            "watchdog_cycles": (self.watchdog_cycles or 0, MAX_WATCHDOG_CYCLES)})
        if self.rx_poll_s > MAX_POLL_S:
            problems.append(f"rx_poll_s (={self.rx_poll_s}) must be <= {MAX_POLL_S}")
        if self.rx_deadline_fraction >= 1.0:
            problems.append(f"rx_deadline_fraction (={self.rx_deadline_fraction}) must be < 1")
        return problems


@dataclass(frozen=True)
class Scenario:
    name: str = "unnamed"
    description: str = ""
    run: RunParams = nested(RunParams)
    plant: PlantParams = nested(PlantParams)
    payload: PayloadSchedule = nested(PayloadSchedule)
    disturbance: DisturbanceParams = nested(DisturbanceParams)
    reference: object = variant(PROFILES, "quintic")
    controller: ControllerParams = nested(ControllerParams)
    drive: DriveParams = nested(DriveParams)
    master: MasterParams = nested(MasterParams)
    metrics: MetricsParams = nested(MetricsParams)
    sensors: SensorParams = nested(SensorParams)
    # faults injected on purpose (docs/faults.md): on the bus, a babbling node, processes
    faults: tuple = variant_list(FAULT_KINDS)
    # the CANopen network (master, nodes, EDS, PDO mappings): a path, else in configs/
    network: str = "canopen/crane.yaml"

    # The run's timing: every node, the MIL run, the sinks and the summary read it here.
    @property
    def period_s(self) -> float:
        """The control period, [s]: one SYNC, one step of the plant, one row."""
        return self.controller.period_s

    @property
    def n_cycles(self) -> int:
        """The cycles of a run: ``run.duration_s`` in periods, rounded to the nearest."""
        return int(round(self.run.duration_s / self.controller.period_s))

    @property
    def end_time_s(self) -> float:
        """The plant time of the last cycle, [s] (cycle k is at k * period_s)."""
        return (self.n_cycles - 1) * self.controller.period_s

    @property
    def grid_points(self) -> int:
        """The points of the disturbance grid: every cycle and some past the end."""
        return int(math.ceil(self.run.duration_s / self.controller.period_s)) + 2

    def disturbance_signals(self) -> tuple[DisturbanceSignal, DisturbanceSignal]:
        """eta_x and eta_phi on the scenario's grid: the MIL run and the drive make them here,
        so their noise (whose scale depends on the grid's length) agrees bit for bit."""
        return tuple(DisturbanceSignal(channel, self.period_s, self.grid_points)
                     for channel in (self.disturbance.eta_x, self.disturbance.eta_phi))

    def check(self) -> list[str]:
        problems = []
        if self.run.settle_time_s >= self.run.duration_s:
            problems.append(f"run.settle_time_s (={self.run.settle_time_s}) must be < "
                            f"run.duration_s (={self.run.duration_s})")
        if self.controller.period_s > self.run.duration_s:
            problems.append("controller.period_s must be <= run.duration_s")
        return problems + self._seed_problems() + memory_problems(self)

    def _seed_problems(self) -> list[str]:
        """Noise seeds numpy takes (a negative one raised ValueError in the middle of a run)."""
        problems = []
        for name in ("eta_x", "eta_phi"):
            channel = getattr(self.disturbance, name)
            for i, c in enumerate(channel.components):
                seed = getattr(c, "seed", 0)
                if not 0 <= seed <= MAX_SEED:
                    problems.append(f"disturbance.{name}.components[{i}].seed (={seed}) must "
                                    f"be 0 .. {MAX_SEED}")
        return problems


def hil_problems(scenario: Scenario) -> list[str]:
    """What a scenario asks that only a MIL run can do (a HIL run refuses it, exit 2)."""
    problems = []
    if scenario.drive.delay_cycles < 1:
        problems.append(f"drive.delay_cycles (={scenario.drive.delay_cycles}) must be >= 1 in "
                        "a HIL run: a drive applies a target at a SYNC after it came (0 is MIL "
                        "only)")
    if scenario.sensors.ideal_measurement:
        problems.append("sensors.ideal_measurement is MIL only: over CAN the frames quantise "
                        "and the drive applies a target at a SYNC after it came")
    return problems


def _gib(n_bytes: float) -> str:
    return f"{n_bytes / (1 << 30):.3g} GiB"


def memory_problems(scenario: Scenario, *, mil: bool = False) -> list[str]:
    """What a run of ``scenario`` would hold beyond ``MEMORY_LIMIT_BYTES``, as config problems:
    the disturbance grid (every run; ``DisturbanceSignal`` makes it; with ``sensors.noise`` on,
    the noise's grids too: ``hil.plant.effects.SensorNoise``), and with ``mil`` the MIL
    run's rows too. The HIL nodes stream their rows to disk, so only the grid counts for them."""
    period, duration = scenario.controller.period_s, scenario.run.duration_s
    where = f"run.duration_s (={duration:g}) at controller.period_s (={period:g})"
    limit = f"more than the limit of {_gib(MEMORY_LIMIT_BYTES)}"
    grid_points = scenario.grid_points
    noise = scenario.sensors.noise
    channels = DISTURBANCE_CHANNELS + (
        NOISE_CHANNELS if noise.position_std_m > 0 or noise.angle_std_rad > 0 else 0)
    grid = channels * grid_points * GRID_BYTES_PER_POINT
    if grid > MEMORY_LIMIT_BYTES:
        what = "disturbance grid" if channels == DISTURBANCE_CHANNELS else \
            "disturbance and sensor-noise grids"
        return [f"{where}: the {what} ({channels} x {grid_points} points "
                f"x {GRID_BYTES_PER_POINT} B) would take {_gib(grid)}, {limit}"]
    cycles = scenario.n_cycles
    if mil and cycles * MIL_BYTES_PER_CYCLE > MEMORY_LIMIT_BYTES:
        return [f"{where}: a MIL run of {cycles} cycles ({MIL_BYTES_PER_CYCLE} B each) would "
                f"take {_gib(cycles * MIL_BYTES_PER_CYCLE)}, {limit}"]
    return []


def load_scenario(path: str | Path) -> Scenario:
    """Reads and validates a scenario YAML file (raises ConfigError listing every problem)."""
    return load_yaml(Scenario, path)


def read_scenario(path: str | Path) -> tuple[Scenario | None, list[str]]:
    """A scenario file and its problems, the wrong values at their defaults (``read_yaml``)."""
    return read_yaml(Scenario, path)

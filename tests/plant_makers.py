"""FMUs of other makers for the plant tests, exported here with PythonFMU (FMI 2.0).

``OTHER_CRANE`` is the crane of eq. (25) written again, as another maker would: its own
variable names, its payload mass a parameter, no disturbance inputs, no velocity outputs,
and its own integrator (the explicit midpoint rule, RK2, at 0.1 ms substeps, where the
project's FMU takes RK4). ``BOUNCING_BALL`` is a plant with no force input at all.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

OTHER_CRANE = '''
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class OtherCrane(Fmi2Slave):
    author = "crane-hil tests"
    description = "gantry crane, eq. (25), explicit midpoint rule"

    PARAMETERS = ("cart_mass", "load_mass", "rope", "gravity", "cart_damping",
                  "rope_damping", "cart_coulomb", "rope_coulomb", "angle_start")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.cart_mass, self.load_mass, self.rope, self.gravity = 2.70, 2.24, 0.795, 9.8065
        self.cart_damping, self.rope_damping = 0.17, 0.04
        self.cart_coulomb, self.rope_coulomb = 0.90, 0.45
        self.angle_start = 0.2
        self.F_trolley, self.cart_pos, self.rope_angle = 0.0, 0.0, 0.2
        self.velocity = [0.0, 0.0]
        self.register_variable(Real("F_trolley", causality=Fmi2Causality.input))
        for name in self.PARAMETERS:
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        for name in ("cart_pos", "rope_angle"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        self.rope_angle = self.angle_start

    def _rates(self, phi, v, w):
        m, M, l = self.load_mass, self.cart_mass, self.rope
        s, c = math.sin(phi), math.cos(phi)
        r_x = (self.F_trolley + m * l * s * w * w - self.cart_damping * v
               - self.cart_coulomb * math.tanh(v / 1e-3))
        r_phi = (-m * self.gravity * l * s - self.rope_damping * w
                 - self.rope_coulomb * math.tanh(w / 1e-3))
        a, det = m * l * c, m * l * l * (M + m * s * s)
        return (m * l * l * r_x - a * r_phi) / det, ((M + m) * r_phi - a * r_x) / det

    def do_step(self, current_time, step_size):
        n = max(1, math.ceil(step_size / 1e-4 - 1e-9))
        h = step_size / n
        x, phi, (v, w) = self.cart_pos, self.rope_angle, self.velocity
        for _ in range(n):
            a_x, a_phi = self._rates(phi, v, w)
            vm, wm = v + 0.5 * h * a_x, w + 0.5 * h * a_phi
            b_x, b_phi = self._rates(phi + 0.5 * h * w, vm, wm)
            x, phi = x + h * vm, phi + h * wm
            v, w = v + h * b_x, w + h * b_phi
        self.cart_pos, self.rope_angle, self.velocity = x, phi, [v, w]
        return all(map(math.isfinite, (x, phi, v, w)))
'''

BOUNCING_BALL = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class BouncingBall(Fmi2Slave):
    description = "a ball dropped on the floor: no force input"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.h, self.v = 1.0, 0.0
        self.register_variable(Real("h", causality=Fmi2Causality.output))
        self.register_variable(Real("v", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.v -= 9.81 * step_size
        self.h += self.v * step_size
        if self.h < 0:
            self.h, self.v = -self.h, -0.8 * self.v
        return True
'''

# the map of OTHER_CRANE in a scenario file: the bench's roles to its names
OTHER_CRANE_MAP = {"force": "F_trolley", "x": "cart_pos", "phi": "rope_angle"}


def export(source: str, module: str, out_dir: Path) -> Path:
    """The FMU PythonFMU builds from ``source`` (saved as ``module``.py), in ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    script = out_dir / f"{module}.py"
    script.write_text(source)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d",
                    str(out_dir)], check=True, capture_output=True, text=True)
    (fmu,) = [p for p in out_dir.glob("*.fmu")]
    return fmu

"""The switching term of eqs. (12) and (22).

``sign``: the paper's K sign(sigma). In discrete time it flips every cycle once sigma is
near zero, so it chatters with amplitude K (docs/paper.md): the paper's "chattering eliminated"
holds only with a smooth term.
``sat``: a boundary layer, K sat(sigma / Phi), linear inside |sigma| < Phi.
"""

from __future__ import annotations

from controller.params import SwitchingParams


def switching_term(p: SwitchingParams, gain_n: float, sigma: float) -> float:
    """K sign(sigma) or K sat(sigma / Phi), in newtons."""
    if p.kind == "sign":
        s = 1.0 if sigma > 0.0 else -1.0 if sigma < 0.0 else 0.0
    else:
        s = sigma / p.boundary_layer
        s = 1.0 if s > 1.0 else -1.0 if s < -1.0 else s
    return gain_n * s

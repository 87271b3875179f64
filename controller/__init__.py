"""The AFSMC of Raja Ismail, That and Ha (eqs. 5-22) and the SMC baseline (eq. 12).

Pure: no I/O, no python-can, fmpy or rerun. ``make_law`` picks the law named in the params.
"""

from controller.params import ControllerParams


def make_law(params: ControllerParams):
    """An ``Afsmc`` or ``Smc`` instance, as ``params.kind`` says."""
    from controller.afsmc import Afsmc
    from controller.smc import Smc

    return {"afsmc": Afsmc, "smc": Smc}[params.kind](params)

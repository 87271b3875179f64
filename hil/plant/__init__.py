"""The plant: the crane FMU and what acts on it.

- ``build``: compiles the FMU from ``fmu/src`` (cached by content hash);
- ``fmu``: ``CranePlant``, the FMU stepped by fmpy with a fast path for the loop;
- ``disturbance``: eta_x(t), eta_phi(t) and the payload schedule m(t), pure functions of time;
- ``effects``: what the drive and its encoders do to the signals (quantisation, the force
  limit, the command delay), shared by the MIL run and the simulated drive.

May import: ``hil.errors``, ``hil.paths``, ``controller.params``; fmpy, numpy, scipy.
"""

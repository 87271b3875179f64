"""The plant: the crane FMU (FMI 2.0 or 3.0), or a user's own FMU, and what acts on it.

- ``build``: compiles the crane FMU, FMI 2.0 or 3.0, from ``fmu/`` (cached by content hash);
- ``crane_md``: the crane's variables, written once, and its two model descriptions;
- ``fmu``: ``CranePlant``, a plant FMU stepped once per cycle, and ``open_plant``, the
  scenario's plant (the crane, or ``plant.fmu`` checked first);
- ``binding``: the loop's FMI calls through ctypes, for FMI 2.0 and 3.0;
- ``roles``: what the bench writes to and reads from a plant FMU; ``check``: what a plant FMU
  must provide, every problem at once;
- ``disturbance``: eta_x(t), eta_phi(t) and the payload schedule m(t), pure functions of time;
- ``effects``: what the drive and its encoders do to the signals (quantisation, the force
  limit, the command delay), shared by the MIL run and the simulated drive.

May import: ``hil.errors``, ``hil.paths``, ``controller.params``; fmpy, numpy, scipy.
"""

"""The CAN nodes of the bench, transport-independent: they get a bus, a codec, a clock and a
recorder from whoever runs them (``hil.runs.assembly``).

- ``drive``: the plant behind CAN: the crane FMU, a servo drive and an encoder;
- ``servo``, ``encoder``, ``devices``: those two CANopen devices (CiA 402, CiA 406);
- ``controller``: the controller node, the plant's CANopen master, running the law;
- ``link``: the controller's view of the configured devices, heartbeat and EMCY consumer;
- ``supervisor``: what the controller makes of the drive each cycle, and the run's outcome;
- ``sync``: the drive's SYNC consumer (which SYNCs step the crane; pure);
- ``reports``: the counters each node returns from ``run()``;
- ``cia402``: the CiA 402 drive state machine (pure);
- ``watchdog``: the drive's communication watchdog (pure).

May import: ``hil.errors``, ``hil.cycle``, ``hil.plant``, ``hil.config``, ``hil.bus``,
``hil.canopen``, ``hil.rundir.schema``, ``controller``; python-can, canopen.
"""

"""The CAN nodes of the bench, transport-independent: they get a bus, a codec, a clock and a
recorder from whoever runs them (``hil.runs.assembly``).

- ``drive``: the plant behind CAN: the crane FMU, a servo drive and an encoder;
- ``servo``, ``encoder``, ``devices``: those two CANopen devices (CiA 402, CiA 406);
- ``controller``: the controller node, the plant's CANopen master, running the law;
- ``link``: the controller's view of the configured devices, heartbeat and EMCY consumer;
- ``cia402``: the CiA 402 drive state machine (pure);
- ``watchdog``: the drive's communication watchdog (pure).

May import: ``hil.errors``, ``hil.cycle``, ``hil.plant``, ``hil.config``, ``hil.bus``,
``hil.canopen``, ``hil.rundir.schema``, ``controller``; python-can, canopen.
"""

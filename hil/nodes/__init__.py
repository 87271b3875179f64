"""The CAN nodes of the bench, transport-independent: they get a bus, a codec, a clock and a
recorder from whoever runs them (``hil.runs.assembly``).

- ``drive``: the simulated servo drive and rope-angle encoder (the plant behind CAN);
- ``controller``: the controller node, the drive's CANopen master, running the law;
- ``cia402``: the CiA 402 drive state machine (pure);
- ``watchdog``: the drive's communication watchdog (pure).

May import: ``hil.errors``, ``hil.cycle``, ``hil.plant``, ``hil.config``, ``hil.bus``,
``hil.rundir.schema``, ``controller``; python-can.
"""

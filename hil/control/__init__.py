"""The master's side of the wire: the controller node that runs the law and is the CANopen
master of the plant's devices. It knows those devices only through the network file, their EDS
files and the frames on the bus, so the same code faces the simulated drive or a real one.

- ``node``: the controller node: bring-up, CiA 402 enable, the stop sequence, its run;
- ``cycles``: its control cycles, each a receive, a decide and a record step;
- ``state``: its state by concept: the phase of its life, the receive window, one SYNC's
  exchange;
- ``link``: its view of the configured devices: TPDO decoding, heartbeat and EMCY consumer;
- ``heartbeat``: the master's own heartbeat (``heartbeat_producer`` of the network file);
- ``timing``: the master's deadlines the scenario leaves unset, from the network file and
  the drive;
- ``supervisor``: what the controller makes of the drive each cycle, and the run's outcome;
- ``applied``: whether an enabled drive applies the force it is commanded (0x6077, 0x6061);
- ``report``: what the controller counts and returns from ``run()``.

May import: ``hil.errors``, ``hil.cycle``, ``hil.config``, ``hil.bus``, ``hil.canopen`` (not
``hil.canopen.slave``), ``hil.rundir.schema``, ``controller``; python-can, canopen. Never
``hil.drive`` nor ``hil.plant``.
"""

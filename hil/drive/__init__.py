"""The plant's side of the wire: the simulated CANopen devices in front of the crane FMU. They
get a bus, a codec, a clock and a recorder from whoever runs them (``hil.runs.assembly``).

- ``node``: the drive node: the crane FMU behind a servo drive and an encoder, stepped on SYNC;
- ``phase``: the node's life as one phase, with the moves allowed written down as data;
- ``answer``: the answer to the last SYNC while it waits for the queue (real time);
- ``crane``: the FMU with the force, disturbances and payload in effect until the next SYNC,
  and the actuator that puts the servo's target into effect;
- ``servo``, ``encoder``, ``devices``: those two CANopen devices (CiA 402, CiA 406) and the
  dispatch of frames to them (the servo receives its RPDOs and gives every object written to
  it its meaning, for an SDO download and an RPDO entry alike);
- ``sync``: the drive's SYNC consumer (which SYNCs step the crane; pure);
- ``watchdog``: the drive's communication watchdog (pure);
- ``report``: what the drive counts and returns from ``run()``.

May import: ``hil.errors``, ``hil.cycle``, ``hil.plant``, ``hil.config``, ``hil.bus``,
``hil.canopen``, ``hil.rundir.schema``; python-can, canopen. Only the runs, the benchmarks
and the CLI above it import it: a master never reaches it.
"""

"""The plant's side of the wire: the simulated CANopen devices in front of the crane FMU. They
get a bus, a codec, a clock and a recorder from whoever runs them (``hil.runs.assembly``).

- ``node``: the drive node: the crane FMU behind a servo drive and an encoder, stepped on SYNC;
- ``servo``, ``encoder``, ``devices``: those two CANopen devices (CiA 402, CiA 406) and the
  dispatch of frames to them;
- ``sync``: the drive's SYNC consumer (which SYNCs step the crane; pure);
- ``watchdog``: the drive's communication watchdog (pure);
- ``report``: what the drive counts and returns from ``run()``.

May import: ``hil.errors``, ``hil.cycle``, ``hil.plant``, ``hil.config``, ``hil.bus``,
``hil.canopen``, ``hil.rundir.schema``; python-can, canopen. Only the runs, the benchmarks
and the CLI above it import it: a master never reaches it.
"""

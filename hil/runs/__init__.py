"""Runs: the only place that wires nodes to buses, recorders and files.

- ``mil``: model-in-the-loop, FMU and law in one process;
- ``assembly``: builds a node with its bus, codec, law, recorder and clock; used by the node
  processes and by the threaded runs alike;
- ``processes``: the drive, controller and logger processes (JSON lines on stdout);
- ``orchestrator``: ``crane-hil run``: bus set-up, processes or threads, progress, collection.

May import everything below it: ``hil.errors``, ``hil.paths``, ``hil.cycle``, ``hil.plant``,
``hil.config``, ``hil.bus``, ``hil.rundir``, ``hil.nodes``, ``hil.recording``.
"""

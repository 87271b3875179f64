"""Runs: the only place that wires nodes to buses, recorders and files.

- ``mil``: model-in-the-loop, FMU and law in one process;
- ``assembly``: builds a node with its bus, codec, law, sink (ring, data writer, recorder)
  and clock; used by the node processes and by the threaded runs alike;
- ``processes``: the drive, controller and logger processes (JSON lines on stdout);
- ``orchestrator``: ``crane-hil run``: bus set-up, one choreography of the nodes, collection;
- ``lineup``: the nodes of a run as processes or as threads, behind one interface;
- ``machine``: the machine under a run (CPU steal, load, CPUs) sampled from /proc, and the
  ``machine`` section of a summary;
- ``soak``: ``crane-hil soak``: a long real-time run and the RSS of each of its processes.

May import everything below it: ``hil.errors``, ``hil.paths``, ``hil.cycle``, ``hil.plant``,
``hil.config``, ``hil.bus``, ``hil.canopen``, ``hil.rundir``, ``hil.drive``, ``hil.control``,
``hil.recording``.
"""

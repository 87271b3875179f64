"""Rerun recordings of every cycle, without disturbing the loop.

- ``recorder``: ``Recorder``, the recorder process that reads a node's shared-memory ring
  (``hil.rundir.ring``, next to the data writer) and sends it to a ``.rrd`` file in blocks;
- ``layout``: which column goes to which series of the node's one entity, the default blueprint;
- ``rrd``: sending blocks, recordings of finished runs, reading a run's files back together,
  the CLI env;
- ``viewer``: ``crane-hil view``;
- ``webproxy``: the local proxy that serves the web viewer page with a Content-Security-Policy,
  so that the page reaches nothing but 127.0.0.1.

May import: ``hil.errors``, ``hil.paths``, ``hil.rundir``; rerun-sdk, numpy.
"""

"""The run directory: the one owner of what a run writes and how it is read back.

- ``schema``: every table's columns (``SIGNALS``, ``DRIVE``, ``CONTROLLER``), ``Table`` (rows
  with named columns) and ``RunDir`` (every file name of a run directory);
- ``files``: writing and reading signals.csv, summary.json and the nodes' files;
- ``metrics``: control metrics, the percentile helper and the longest gaps between cycles;
- ``machine``: the ``machine`` section of a summary (steal, load, gaps) and its lines;
- ``summary``: the summary of a MIL run, the join of both nodes' rows of a HIL run, and the
  summary table printed at the end.

May import: ``hil.errors``, ``hil.config``; numpy. Never a node, the bus, fmpy or Rerun.
"""

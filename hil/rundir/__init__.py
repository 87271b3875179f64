"""The run directory: the one owner of what a run writes and how it is read back.

- ``schema``: every table's columns (``SIGNALS``, ``DRIVE``, ``CONTROLLER``), ``Table`` (rows
  with named columns) and ``RunDir`` (every file name of a run directory);
- ``files``: writing and reading signals.csv, summary.json and the nodes' files;
- ``metrics``: control metrics and the percentile helper;
- ``summary``: the summary of a MIL run, the join of both nodes' rows of a HIL run, and the
  summary table printed at the end;
- ``prepare``: ``prepare_run_dir``, the checks, the lock and the clean-up before a run writes
  a directory.

May import: ``hil.errors``, ``hil.config``; numpy. Never a node, the bus, fmpy or Rerun.
"""

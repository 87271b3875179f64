"""The run directory: the one owner of what a run writes and how it is read back.

- ``schema``: every table's columns (``SIGNALS``, ``DRIVE``, ``CONTROLLER``), ``Table`` (rows
  with named columns) and ``RunDir`` (every file name of a run directory);
- ``files``: writing and reading signals.csv, summary.json and the nodes' files;
- ``ring``: the shared-memory ring a node's loop copies each row into, and its readers;
- ``stream``: node tables on disk as Arrow IPC streams, written block by block, read back
  also when cut short;
- ``writer``: the data writer process that streams a node's ring to disk, with its disk
  reservation;
- ``sink``: ``NodeSink``, what a node records into (ring, data writer, event log);
- ``metrics``: control metrics, the percentile helper and the longest gaps between cycles;
- ``machine``: the ``machine`` section of a summary (steal, load, gaps) and its lines;
- ``fault_list``: every fault of the scenario in the summary, whether and when it fired;
- ``summary``: the summary of a MIL run, the join of both nodes' rows of a HIL run, and the
  summary table printed at the end;
- ``prepare``: ``prepare_run_dir``, the checks, the lock and the clean-up before a run writes
  a directory.

May import: ``hil.errors``, ``hil.config``; numpy, pyarrow. Never a node, the bus, fmpy or
Rerun.
"""

"""Sweeps: a family of scenarios run as independent points on Ray, into one results table.

- ``spec``: the sweep file (a base scenario, grid axes and seeded random axes over any
  scenario key, controller variants, thresholds) and the points it expands to, each keyed by
  its resolved scenario;
- ``point``: one point run where Ray puts it (a MIL run, or lockstep HIL on the virtual bus),
  as one row; a failure is a row with its error;
- ``cluster``: the Ray session (local, or an existing cluster by address) and what reaches the
  workers through it: the code as the runtime environment's working directory, the FMU
  through the object store;
- ``results``: ``results.parquet`` (columns ``hil.rundir.schema.RESULTS``), read back for a
  rerun that skips the points already done;
- ``runner``: ``crane-hil sweep``: the points in flight, the progress bar with its ETA, a
  row written as each point ends (Ctrl-C keeps them).

A point's result depends on its resolved scenario alone: the same points give bitwise the same
rows with one worker or many, and as ``crane-hil mil`` of each point alone.

May import everything below it: ``hil.errors``, ``hil.paths``, ``hil.cycle``, ``hil.plant``,
``hil.config``, ``hil.bus``, ``hil.canopen``, ``hil.rundir``, ``hil.drive``, ``hil.control``,
``hil.recording``, ``hil.runs``; ray, numpy, pyarrow.
"""

"""PNG figures and Markdown tables of run directories (``crane-hil report``).

- ``run``: a run directory loaded for plotting;
- ``style``: figure helpers shared by the figures;
- ``paper``: the paper's Fig. 3-5 panels; ``timing``: the timing figure of a HIL run;
- ``comparison``: controllers compared on one scenario; ``write``: ``write_report``.

May import: ``hil.errors``, ``hil.rundir``; matplotlib, numpy, scipy. Never fmpy, python-can.
"""

"""Benchmarks (``crane-hil bench``): each prints a table and writes JSON. Ratios within one
run are what to compare; absolute times drift on shared machines.

- ``suite``: all of them in one run (``crane-hil bench`` with no name), each figure next to
  its baseline from the same run, and the targets table (``tables``: what it prints);
- ``floor``: an empty loop at a node's period, priority and CPU, the floor of real time;
- ``runs``: the scenario of the suite's HIL runs and lockstep per transport;
- ``realtime``: the real-time rows: 1 kHz in pairs (floor, run, ...; ``pairs``: the
  paired ratios and the merged figures), 2 kHz, 1 kHz beside CPU hogs (``hogs``);
- ``wire``: the wire-timed round trip at 1 Mbit/s against its model;
- ``targets``: each target of the suite, judged on one run;
- ``mil``: MIL cost per cycle next to the plant alone, as a ratio to ``fmpy.simulate_fmu``;
- ``hil``: real-time and lockstep HIL runs over the UDP bus;
- ``codec``: the compiled frame codec against cantools;
- ``recording``: what recording costs the loop;
- ``faults``: what the fault wrapper costs a frame.

May import everything but ``hil.cli``.
"""

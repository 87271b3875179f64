"""Benchmarks (``crane-hil bench``): each prints a table and writes JSON. Ratios within one
run are what to compare; absolute times drift on shared machines.

- ``suite``: all of them in one run (``crane-hil bench`` with no name), each figure next to
  its baseline from the same run, and the targets table (``tables``: what it prints);
- ``floor``: an empty loop at a node's period, priority and CPU, the floor of real time;
- ``runs``: the HIL runs of the suite: lockstep per transport, real time at 1 and 2 kHz,
  the wire-timed round trip;
- ``mil``: MIL cost per cycle next to the plant alone, as a ratio to ``fmpy.simulate_fmu``;
- ``hil``: real-time and lockstep HIL runs over the UDP bus;
- ``lockstep``: the suite's UDP lockstep row alone, next to its hop floor;
- ``codec``: the compiled frame codec against cantools;
- ``recording``: what recording costs the loop;
- ``faults``: what the fault wrapper costs a frame.

May import everything but ``hil.cli``.
"""

"""Benchmarks (``crane-hil bench``): each prints a table and writes JSON. Ratios within one
run are what to compare; absolute times drift on shared machines.

- ``mil``: MIL cost per cycle next to the plant alone, as a ratio to ``fmpy.simulate_fmu``;
- ``hil``: real-time and lockstep HIL runs over the UDP bus;
- ``codec``: the compiled frame codec against cantools;
- ``recording``: what recording costs the loop.

May import everything but ``hil.cli``.
"""

"""The CAN bus: frames, transports, and the log of what went over the wire.

- ``codec``, ``layout``: the frame codec, compiled once from ``configs/crane.dbc``;
- ``transport``: bus configs and ``NodeBus`` (python-can: socketcan, udp_multicast, virtual);
- ``netns``: the private network namespace of the UDP multicast bus;
- ``canlog``: the bus logger (BLF);
- ``faults``: fault injection on a node's bus (drop, delay, duplicate, reorder, corrupt,
  silence), ``babble``: a babbling node, ``process_faults``: SIGKILL / SIGSTOP to a process
  (the specs are in ``hil.config.faults``, docs/faults.md).

May import: ``hil.errors``, ``hil.paths``, ``hil.config``; python-can, cantools. Never a node.
"""

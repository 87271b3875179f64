"""The CAN bus: frames, transports, and the log of what went over the wire.

- ``codec``, ``layout``: the frame codec, compiled once from ``configs/crane.dbc``;
- ``base``: ``NodeBus``, the bus a node sees (``recv``, ``send``, ``send_frame``, own IDs,
  ``shutdown``), and ``CanBus``, a python-can bus as one; ``transport``: bus configs and
  ``open_bus``, which builds a node's layers (transport, wire timing, faults) from them;
- ``netns``: the private network namespace of the UDP multicast bus; ``udp``: its hot
  path (python-can's socket read and written directly, in python-can's wire format);
  ``mmsg``: several datagrams in one system call (``sendmmsg``);
- ``canlog``: the bus logger (BLF);
- ``faults``: fault injection on a node's bus (drop, delay, duplicate, reorder, corrupt,
  silence), each fault in a direction an ``injector``; ``babble``: a babbling node,
  ``process_faults``: SIGKILL / SIGSTOP to a process at a cycle the controller cues (the
  specs are in ``hil.config.faults``, docs/faults.md); ``run_clock``: the run's clock every
  fault is scheduled on (the master's SYNC count since time zero);
- ``wire``: a classical CAN frame's exact length in bit times (stuff bits, CRC), pure;
- ``timeline``: wire-timed delivery on the emulated buses (``bus.bitrate``);
- ``load``: bus load per cycle, from a CAN log or from the frames of one cycle;
- ``echo``: a bus without the echo of a client's own frames.

May import: ``hil.errors``, ``hil.paths``, ``hil.cycle`` (the clock the wire-timed delivery
sleeps on), ``hil.config``; python-can, cantools. Never a node.
"""

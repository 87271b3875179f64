"""CANopen (CiA 301, with the CiA 402 and CiA 406 device profiles): the network file, the object
dictionaries of the shipped EDS files, PDO layouts derived from the mapping, the slave side the
simulated devices are built on, the master side the controller configures its network with, and
the DBC generated from the network.

- ``network``: the network file (master, nodes, SDO writes, PDO mappings, heartbeats);
- ``od``: object dictionaries from EDS files, and the units they define (``Scaling``);
- ``pdo``: a PDO mapping compiled into a frame codec (the 1 kHz path);
- ``slave``: a CiA 301 slave: NMT, boot-up, heartbeat, SDO server, PDO engine, EMCY;
- ``master``: NMT, SDO configuration and the scan of ``crane-hil probe``;
- ``dbc``: ``configs/crane.dbc`` from the network file.

May import: ``hil.errors``, ``hil.paths``, ``hil.config``, ``hil.bus``; canopen, python-can.
"""

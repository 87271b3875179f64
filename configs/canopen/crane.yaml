# The CAN network of the crane bench: a ros2_canopen / Lely dcfgen bus file (docs/canopen.md,
# "The network file's dialect"; crane-hil network export writes the flat form dcfgen reads).
# The controller (the CANopen master) applies this at start-up: NMT reset communication,
# boot-ups, the SDO writes and PDO mappings below, heartbeat times, NMT start, CiA 402 enable.
# COB-IDs are the predefined connection set: drive node 1 (TPDO1 0x181, RPDO1 0x201,
# EMCY 0x081, heartbeat 0x701), encoder node 2 (TPDO1 0x182, EMCY 0x082, heartbeat 0x702).
master:
  node_id: 127
  sync_overflow: 240        # SYNC carries a counter 1..240 (0x1019); 0: SYNC without data
  heartbeat_consumer: true  # a node silent for heartbeat_multiplier x its period ends the run
  heartbeat_multiplier: 3   # bench: the default of each node's (Lely's per-node meaning)
  boot_time: 5000           # ms for every boot-up (Lely: boot_time)

nodes:
  drive:
    node_id: 1
    dcf: crane_drive.eds    # CiA 402 servo drive, linear axis, cyclic synchronous torque
    role: drive
    heartbeat_producer: 100 # ms (0x1017)
    sdo:
      - {index: 0x6060, sub_index: 0, value: 10}   # mode of operation: cyclic synchronous torque
      - {index: 0x6007, sub_index: 0, value: 1}    # abort connection (NMT leaves OPERATIONAL): fault
    rpdo:
      1:
        enabled: true
        cob_id: auto
        transmission: 1     # synchronous: acts at the next SYNC
        mapping:
          - {index: 0x6040, sub_index: 0}   # controlword
          - {index: 0x6071, sub_index: 0}   # target torque (per mille of 0x6076: force)
    tpdo:
      1:
        enabled: true
        cob_id: auto
        transmission: 1     # on every SYNC
        mapping:
          - {index: 0x6041, sub_index: 0}   # statusword
          - {index: 0x6064, sub_index: 0}   # position actual value (increments)
          - {index: 0x6077, sub_index: 0}   # torque actual value (per mille: force)

  encoder:
    node_id: 2
    dcf: crane_encoder.eds  # CiA 406 single-turn absolute encoder, 22 bits
    role: encoder
    heartbeat_producer: 100
    tpdo:
      1:
        enabled: true
        cob_id: auto
        transmission: 1
        mapping:
          - {index: 0x6004, sub_index: 0}   # position value (measuring units, mod 0x6002)

# A bus file in ros2_canopen's documented form (bus.yml of a canopen_tests-style package), not
# edited for crane-hil: the foreign CiA 402 drive and CiA 406 encoder of
# tests/foreign_devices.py at node ids 3 and 4. No role key: the bench takes it from 0x1000.
options:
  dcf_path: "@BUS_CONFIG_PATH@"

master:
  node_id: 1
  driver: "ros2_canopen::MasterDriver"
  package: "canopen_master_driver"
  sync_period: 1000

defaults:
  driver: "ros2_canopen::Cia402Driver"
  package: "canopen_402_driver"
  period: 10
  heartbeat_producer: 100
  revision_number: 1

nodes:
  trolley_drive:
    node_id: 3
    dcf: "foreign_drive.eds"
    position_mode: 10
    sdo:
      - {index: 0x6060, sub_index: 0, value: 10}
    rpdo:
      1:
        enabled: true
        cob_id: "auto"
        transmission: 0x01
        mapping:
          - {index: 0x6040, sub_index: 0}
          - {index: 0x6071, sub_index: 0}
    tpdo:
      1:
        enabled: true
        cob_id: "auto"
        transmission: 0x01
        mapping:
          - {index: 0x6041, sub_index: 0}
          - {index: 0x6064, sub_index: 0}
          - {index: 0x6077, sub_index: 0}
  rope_encoder:
    node_id: 4
    dcf: "foreign_encoder.eds"
    driver: "ros2_canopen::ProxyDriver"
    package: "canopen_proxy_driver"
    tpdo:
      1:
        enabled: true
        cob_id: "auto"
        transmission: 0x01
        mapping:
          - {index: 0x6004, sub_index: 0}

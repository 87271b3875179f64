"""CiA 301 constants both sides of the wire use: NMT states and commands, SDO abort codes,
PDO COB-ID flags, EMCY error codes and error register bits.

A master (``hil.control``, ``hil.canopen.master``) and a simulated slave (``hil.drive``,
``hil.canopen.slave``) each import these from here, never from each other.
"""

# NMT states as a heartbeat or a boot-up carries them (CiA 301 7.2.8.3.2).
INITIALISING, STOPPED, OPERATIONAL, PRE_OPERATIONAL = 0x00, 0x04, 0x05, 0x7F
NMT_STATES = {INITIALISING: "INITIALISING", STOPPED: "STOPPED", OPERATIONAL: "OPERATIONAL",
              PRE_OPERATIONAL: "PRE-OPERATIONAL"}
# What a heartbeat consumer calls a state byte of 0: the boot-up message.
NMT_STATE_NAMES = {**NMT_STATES, INITIALISING: "boot-up"}

# NMT command specifiers (the first byte of a frame on COB-ID 0x000).
NMT_START, NMT_STOP, NMT_PRE_OPERATIONAL = 0x01, 0x02, 0x80
NMT_RESET_NODE, NMT_RESET_COMMUNICATION = 0x81, 0x82

# PDO communication parameter, COB-ID sub-index 1: bit 31 set = PDO not valid.
PDO_INVALID = 1 << 31

# SDO abort codes (CiA 301 table 22).
ABORT_COMMAND_SPECIFIER = 0x05040001  # client/server command specifier not valid or unknown
ABORT_UNSUPPORTED_ACCESS = 0x06010000
ABORT_NOT_EXIST = 0x06020000
ABORT_NOT_MAPPABLE = 0x06040041
ABORT_PDO_LENGTH = 0x06040042
ABORT_SUB_NOT_EXIST = 0x06090011
ABORT_VALUE_RANGE = 0x06090030
ABORT_VALUE_HIGH = 0x06090031
ABORT_VALUE_LOW = 0x06090032
ABORT_DEVICE_STATE = 0x08000022

# EMCY error codes (CiA 301 table 21, CiA 402 for 0x8700) and error register bits (0x1001);
# docs/canopen.md lists which cause sends which.
EMCY_RESET = 0x0000               # error reset or no error
EMCY_COMMUNICATION = 0x8100       # communication, generic (NMT left OPERATIONAL: 0x6007)
EMCY_HEARTBEAT = 0x8130           # life guard or heartbeat error (0x1016 consumer)
EMCY_RPDO_TIMEOUT = 0x8250        # RPDO timeout (no synchronous RPDO for 0x2003 SYNCs)
EMCY_SYNC_LOST = 0x8700           # sync controller (CiA 402: no SYNC for 0x2002 periods)
ERROR_REGISTER_COMMUNICATION = 0x11  # generic + communication

# SocketCAN on real hardware. The bitrate is set on the interface, not by the bench:
#   sudo ip link set can0 type can bitrate 1000000 && sudo ip link set up can0
# The bench checks that the interface exists and is up, and records the bitrate given here.
interface: socketcan
channel: can0
bitrate: 1000000

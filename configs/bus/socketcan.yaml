# SocketCAN on a virtual CAN interface (create it with: sudo modprobe vcan &&
# sudo ip link add dev vcan0 type vcan && sudo ip link set up vcan0).
interface: socketcan
channel: vcan0

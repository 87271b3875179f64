# As udp_multicast.yaml, with the wire timing of a 1 Mbit/s CAN bus: each frame takes its exact
# length in bits, frames queue and go out lowest ID first (hil/bus/timeline.py).
interface: udp_multicast
channel: 239.74.163.2
port: 43113
private_netns: true
bitrate: 1000000

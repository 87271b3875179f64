# python-can's UDP multicast bus, confined to a private network namespace that the bench
# creates for the run (loopback only: nothing leaves the host). Needs root (ip netns).
interface: udp_multicast
channel: 239.74.163.2      # IPv4 group, routed to lo inside the namespace
port: 43113
private_netns: true

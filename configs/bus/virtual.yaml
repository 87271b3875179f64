# python-can's in-process virtual bus: both nodes run as threads of one process (fast tests).
interface: virtual
channel: crane-hil

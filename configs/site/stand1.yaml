# Stand 1: the real drive and sensors on socketcan can0 at 1 Mbit/s.
# Set the interface up first (bitrate is a netdev property, not set by python-can):
#   ip link set can0 type can bitrate 1000000 restart-ms 100 berr-reporting on
#   ip link set can0 txqueuelen 1000 && ip link set can0 up
hardware:
  kind: cia402
  simulate: false             # the real devices (base.yaml simulates them on a virtual bus)
  bus: {interface: socketcan, channel: can0, bitrate: 1000000}
  layout: mill
  nodes:
    drive: {node_id: 5}

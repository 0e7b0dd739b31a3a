# Hardware-in-the-loop across processes with no CAN hardware: agc-sim and agc-run on python-can's
# udp_multicast interface (needs msgpack: pip install 'python-can[multicast]'). Run both in a
# private network namespace with only loopback, so no datagram leaves the machine (docs/can.md):
#   agc-sim -c configs/site/hil-udp.yaml &
#   agc-run -c configs/site/hil-udp.yaml --clock lockstep --scenario step-10um --duration 2
hardware:
  kind: cia402
  simulate: false             # agc-sim serves the nodes from its own process
  bus: {interface: udp_multicast, channel: 239.74.163.2}
  layout: mill

# The CiA 402 driver against the simulated mill on an in-process virtual bus: the same driver
# code as on the stand, with the plant behind simulated CANopen nodes (sim_backend.SimulatedMill).
#   agc-run -c configs/site/simulated-can.yaml --clock lockstep --duration 2
hardware:
  kind: cia402
  simulate: true              # start a SimulatedMill behind the virtual bus
  bus: {interface: virtual, channel: agc0}
  layout: mill                # configs/bus/mill.yaml

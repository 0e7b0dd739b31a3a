# CANopen layout of one AGC stand (in the spirit of ros2_canopen's bus.yml). docs/can.md section 1.
#   drive    node 5, CiA 402: RPDO1 controlword + target velocity, TPDO1 statusword + velocity + torque
#   encoder  node 6, CiA 406: TPDO1 position value (1 nm steps)
#   pressure node 7, CiA 404: TPDO1 both chamber pressures (INTEGER32, Pa)
# Any key can be overridden from the hardware section, e.g. --set hardware.nodes.drive.node_id=9.
# Integers may be written in hex (0x6040). The SYNC period (0x1006) is the loop period.
master:
  node_id: 1
  heartbeat_ms: 10            # master heartbeat, produced by the control loop itself
  sync_window_us: 800         # 0x1007 on every node; the master collects TPDOs this long
  sdo_timeout_ms: 300
  bootup_timeout_ms: 2000
  enable_timeout_ms: 2000
nodes:
  drive:
    node_id: 5
    eds: agc_drive.eds        # drivers/eds/, or a path
    profile: 402
    heartbeat_ms: 10          # 0x1017 producer heartbeat
    heartbeat_timeout_ms: 30  # the master's consumer timeout for this node
    sdo:                      # written in this order at bring-up, each read back
      - {index: 0x1029, sub_index: 1, value: 1}   # communication error: stay OPERATIONAL (0x6007 acts)
      - {index: 0x60A9, value: 0xFDB44700}        # velocity unit 0.001 rpm (prefix -3, rev/min)
    rpdo:
      1:
        transmission: 1       # synchronous: actuated at the next SYNC
        mapping:
          - {index: 0x6040, signal: controlword}
          - {index: 0x60FF, signal: omega_cmd}
    tpdo:
      1:
        transmission: 1       # sampled and sent at every SYNC
        mapping:
          - {index: 0x6041, signal: statusword}
          - {index: 0x606C, signal: omega}
          - {index: 0x6077, signal: torque}
  encoder:
    node_id: 6
    eds: agc_encoder.eds
    profile: 406
    heartbeat_ms: 10
    heartbeat_timeout_ms: 30
    check:                    # read-only objects that must match the scaling below
      - {index: 0x6005, sub_index: 1, value: 1}   # position step 1 nm
    tpdo:
      1:
        transmission: 1
        mapping:
          - {index: 0x6004, signal: x}
  pressure:
    node_id: 7
    eds: agc_pressure.eds
    profile: 404
    heartbeat_ms: 10
    heartbeat_timeout_ms: 30
    sdo:
      - {index: 0x6131, sub_index: 1, value: 0x00220000}   # channel 1 in Pa (CiA 303-2)
      - {index: 0x6131, sub_index: 2, value: 0x00220000}
      - {index: 0x6132, sub_index: 1, value: 0}            # no decimal digits
      - {index: 0x6132, sub_index: 2, value: 0}
    tpdo:
      1:
        transmission: 1
        mapping:
          - {index: 0x9130, sub_index: 1, signal: p_a}     # cap side
          - {index: 0x9130, sub_index: 2, signal: p_b}     # rod side
drive:
  node: drive
  mode: csv                   # csv (cyclic synchronous velocity, 9) | pv (profile velocity, 3)
  fallback: pv                # when the drive lacks csv (0x6502): pv | none
  speed_limit: 314.0          # [rad/s] 0x6080 (rpm, rounded up) and 0x607F
  acceleration: 2.0e4         # [rad/s^2] PV ramps 0x6083/0x6084
  quick_stop_deceleration: 2.0e4   # [rad/s^2] 0x6085
  velocity_threshold: 0.105   # [rad/s] 0x606F, "stopped" below 1 rpm
  quick_stop_option: 2        # 0x605A: quick-stop ramp, then SWITCH ON DISABLED
  fault_reaction_option: 2    # 0x605E: quick-stop ramp
  abort_connection_option: 3  # 0x6007: quick stop when the master's heartbeat is lost
  master_heartbeat_timeout_ms: 30   # 0x1016 on the drive: 3 master heartbeats
signals:                      # si = factor * raw + offset; range: the sensor's measuring range
  x:         {factor: 1.0e-9, range: [0.0, 0.1]}            # [m] encoder counts of 1 nm
  p_a:       {factor: 1.0, range: [0.0, 4.0e7]}             # [Pa]
  p_b:       {factor: 1.0, range: [0.0, 4.0e7]}             # [Pa]
  omega:     {factor: 1.0471975511965976e-4}                # [rad/s] 0.001 rpm
  omega_cmd: {factor: 1.0471975511965976e-4}                # [rad/s] 0.001 rpm
  torque:    {factor: 0.05}                                 # [N m] per mille of 0x6076 = 50 N m

# agc_rt embedded default: the simulated mill, real time at 1 kHz.
# Merge order: base.yaml < --scenario < -c files (in order) < --set dotted.key=value.
# Units are SI everywhere (m, m/s, Pa, rad/s, s, N).
loop:
  rate_hz: 1000.0
  clock: realtime          # realtime | lockstep (virtual time, as fast as possible)
  duration: null           # [s]; null runs until stopped
  status_every: 1.0        # [s] status line period on stderr (0 = off)
  pacer: periodic          # periodic (absolute deadlines) | hardware (kernel-timed SYNC); docs/daemon.md
  spin: 1.0e-4             # [s] busy-wait before each deadline
  on_trip: auto            # auto (wait for agc-ctl reset if the control socket is on) | exit | wait
  rt:                      # real-time setup after bring-up; each refused step warns and goes on
    priority: 50           # SCHED_FIFO priority of the loop thread (null = keep)
    cpus: null             # e.g. [3] with isolcpus=3
    mlockall: true
    gc: freeze             # default | freeze | manual
    switch_interval: 5.0e-4
    timer_slack_ns: 1
    cpu_dma_latency: true
limits:
  omega_max: 300.0         # [rad/s] speed command saturation (motor limit 314)
  slew_max: 2.0e4          # [rad/s^2] speed command rate limit (= drive acceleration limit)
safety:
  x_min: 0.0               # [m]
  x_max: 0.100             # [m] stroke
  p_min: -1.0e5            # [Pa] a reading below this is an open circuit
  p_max: 3.0e7             # [Pa]
  max_stale_cycles: 3
  max_consecutive_overruns: 50
  omega_max: 330.0         # [rad/s] measured motor speed beyond this is overspeed
  max_saturated_cycles: 3000  # controller saturated this long: the target cannot be reached (0 = off)
  max_stall: 0.5           # [s] one gap between cycles longer than this trips (0 = off)
  max_following_error: 50.0e-6  # [m] |reference - position| beyond this ... (0 = off; docs/daemon.md)
  following_time: 0.05     # [s] ... for longer than this trips (zero speed)
run:
  x0: 0.08206              # [m] initial position
  seed: 1
plant:
  preset: S                # S (paper, symmetric) | R (single-rod); every CylinderParams field settable
model:
  mismatch: {}             # controllers' nominal model = plant x these factors, e.g. {beta_e: 0.8, C_t: 1.3}
sensors: {}                # simulated sensors (sim_backend.sensors.SensorParams); defaults: 0.1 um, 16-bit pressures
controller:
  kind: arc_lugre          # arc_lugre | arc_lugre_paper | fuzzy_imc | pid (docs/controllers.md)
reference:
  kind: hold               # hold | scurve | sine; hold defaults to run.x0
hardware:
  # cia402: the CANopen driver (drivers/) talking to a SimulatedMill on an in-process virtual bus,
  # the same driver code as on the stand. sim: the plant in-process, no CAN (fast studies).
  # Options per kind live side by side, so `--set hardware.kind=sim` just works.
  kind: cia402
  cia402:
    simulate: true         # start a SimulatedMill behind the virtual bus (configs/site/stand1.yaml: a real bus)
    bus: {interface: virtual, channel: agc0}
    layout: mill           # configs/bus/mill.yaml
  sim: {}
log:
  enabled: true            # agc-run logs every cycle to MCAP; --no-log (or false) turns it off
  dir: logs                # files named after the start time: logs/agc-YYYYmmdd-HHMMSS.mcap
  writer: process          # process | thread: where encoding runs (docs/logging.md, tools/bench_log.py)
control: {}
metrics:
  window: [2.0, null]
  settle_from: 0.0
  band: 2.0e-6
scenario:
  name: hold
  description: Hold the initial position, open gap.

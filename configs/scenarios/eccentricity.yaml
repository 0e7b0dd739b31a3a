# Roll eccentricity while rolling (issue 15; docs/controllers.md sec. 6). Plant scale: a 4-high
# stand with work rolls of 0.45 m and backup rolls of 0.8 m diameter rolling at 600 kN against
# 1.5 GN/m; the strip speed ramps from 1.0 to 1.5 m/s between 2 and 4 s, so the work roll turns at
# 4.44 -> 6.67 rad/s and the backup roll at 0.5625 of that. Runouts of 1-3 um of the rolls become
# force through the bite's stiffness (1.5 kN per um): backup roll 4 kN at 1x and 1 kN at 2x, work
# roll 3 kN at 1x, 1.5 kN at 2x and 0.5 kN at 3x of its turn (2.5-20 rad/s). The work-roll speed is
# measured (Measurement.roll_speed; the in-process mill reports it, hardware.roll_speed_gain makes
# it wrong, a sensor fault on roll_speed makes it missing; over CANopen the drive's second encoder,
# on the work roll, sends it in the drive's TPDO2, mapped below). The harmonic list below is the stand's
# geometry for the controllers' harmonic compensation (switched on by controller.rejection.harmonic).
# Metrics: max and rms over 1-6 s, the error at each component's order (metrics.orders).
scenario: {name: eccentricity, description: "roll eccentricity at the backup- and work-roll turns and harmonics, roll speed ramping 4.44 -> 6.67 rad/s"}
loop: {duration: 6.0}
run: {x0: 0.08206}
plant:
  Ks: 1.5e9
  F_L0: 600.0e3
  x_ref: 0.08206
  disturbance:
    eccentricity:
      speed: 4.44
      speed_end: 6.67
      ramp: [2.0, 4.0]
      components:
        - {ratio: 0.5625, amplitude: 4000.0, phase: 0.0}
        - {ratio: 1.125, amplitude: 1000.0, phase: 1.0}
        - {ratio: 1.0, amplitude: 3000.0, phase: 0.5}
        - {ratio: 2.0, amplitude: 1500.0, phase: 2.0}
        - {ratio: 3.0, amplitude: 500.0, phase: 4.0}
hardware:
  cia402:  # the roll speed over CANopen: CiA 402 0x60E5:1 (additional velocity actual value) of the
    # drive, in its velocity unit 0.001 rpm (0x60A9); a layout without it gives NaN (compensation off)
    nodes:
      drive:
        tpdo:
          2:
            transmission: 1
            mapping: [{index: 0x60E5, sub_index: 1, signal: roll_speed}]
    signals:
      roll_speed: {factor: 1.0471975511965976e-4}  # [rad/s] per 0.001 rpm = 2 pi / 60 / 1000
reference: {kind: hold, x0: 0.08206}
metrics: {window: [1.0, null], settle_from: 1.0, band: 1.0e-6, orders: [0.5625, 1.125, 1.0, 2.0, 3.0]}
controller:  # per kind, so that --controller KIND (which leaves the flat keys out) keeps it
  pid: {rejection: {harmonics: [0.5625, 1.125, 1.0, 2.0, 3.0]}}
  fuzzy_imc: {rejection: {harmonics: [0.5625, 1.125, 1.0, 2.0, 3.0]}}
  arc_lugre: {rejection: {harmonics: [0.5625, 1.125, 1.0, 2.0, 3.0]}}
  arc_lugre_paper: {rejection: {harmonics: [0.5625, 1.125, 1.0, 2.0, 3.0]}}
sensors:
  position_quantum: 1.0e-7
  position_noise: 5.0e-8
  pressure_noise: 1.0e4
model:
  mismatch: {sigma0: 0.7, Fc: 0.7, Fs: 0.7, sigma1: 0.5, sigma2: 0.75}

# Rolling-force variation with coating weight and tension (issue 15; docs/controllers.md sec. 6).
# Plant scale: +-2 % coating-weight variation on a 600 kN pass is about 1 % rms of the force:
# 6 kN rms, band-limited to 1-30 rad/s (0.16-4.8 Hz: coating and tension changes at 1-2 m/s over
# 0.3-6 m of strip), drawn as a random-phase multisine of 16 components (seeded by
# plant.disturbance.variation.seed; tools/disturbance_table.py sets it to the run's seed).
# Metrics: max and rms over 1-6 s.
scenario: {name: force-variation, description: "band-limited random rolling force, 6 kN rms over 1-30 rad/s, seeded"}
loop: {duration: 6.0}
run: {x0: 0.08206}
plant:
  Ks: 1.5e9
  F_L0: 600.0e3
  x_ref: 0.08206
  disturbance:
    variation: {rms: 6000.0, band: [1.0, 30.0], components: 16, seed: 1}
reference: {kind: hold, x0: 0.08206}
metrics: {window: [1.0, null], settle_from: 1.0, band: 1.0e-6}
sensors:
  position_quantum: 1.0e-7
  position_noise: 5.0e-8
  pressure_noise: 1.0e4
model:
  mismatch: {sigma0: 0.7, Fc: 0.7, Fs: 0.7, sigma1: 0.5, sigma2: 0.75}

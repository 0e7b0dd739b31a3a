# Condition "nominal" (docs/controls.md 5.4, 2): the controllers' friction model is off and the
# sensors are noisy. The mismatch scales sigma0, Fc and Fs together (the Stribeck *shape*
# alpha0 = Fc/sigma0, alpha1 = (Fs - Fc)/sigma0 stays known, as the ARC assumes), so the ARC's
# initial theta_hat = [sigma0, sigma1, sigma1 + sigma2] is [0.7, 0.5, 0.6] x true:
# sigma1 0.5 x 3e4 + sigma2 0.75 x 2e4 = 0.6 x 5e4. The baselines see the same wrong model.
# Sensors: 0.1 um quantisation + 0.05 um RMS position noise, 10 kPa RMS per pressure channel.
sensors:
  position_quantum: 1.0e-7
  position_noise: 5.0e-8
  pressure_noise: 1.0e4
model:
  mismatch: {sigma0: 0.7, Fc: 0.7, Fs: 0.7, sigma1: 0.5, sigma2: 0.75}

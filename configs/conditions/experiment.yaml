# Condition "experiment-like" (docs/controls.md 5.4, 3): the nominal friction errors plus
# leakage +30 % and bulk modulus -20 % in the controllers' model, a standard magnetostrictive
# sensor (1 um quantisation), 1.5 % pump flow ripple and the rolling-force disturbance
# (6 kN at 2.5 rad/s + 2 kN at 31.4 rad/s). The step scenarios are already loaded (Ks = 1.5e9,
# 600 kN); the sinusoid keeps its open gap (2 mm against 1.5 GN/m would need 3 MN, twice the
# cylinder's force) and gets the disturbance as a force on the piston.
sensors:
  position_quantum: 1.0e-6
  position_noise: 5.0e-8
  pressure_noise: 1.0e4
plant:
  ripple: 0.015
  disturbance: {amplitudes: [6000.0, 2000.0], omegas: [2.5, 31.4]}
model:
  mismatch: {sigma0: 0.7, Fc: 0.7, Fs: 0.7, sigma1: 0.5, sigma2: 0.75, beta_e: 0.8, C_t: 1.3}

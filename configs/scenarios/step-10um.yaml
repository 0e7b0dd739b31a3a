# The paper's S-curve step during rolling (Sec. 7): 82.06 -> 82.07 mm, loaded mill
# (Ks = 1.5e9 N/m, 600 kN rolling force) with the rolling-force disturbance 6 kN at 2.5 rad/s + 2 kN at 31.4 rad/s.
# Septic S-curve from t0 = 1 s over T_r = 1 s; steady-state window [t0 + T_r + 1 s, end] (docs/controls.md 5.2-5.3).
scenario: {name: step-10um, description: "S-curve step of 10 um, loaded mill with rolling disturbance"}
loop: {duration: 6.0}
run: {x0: 0.08206}
plant:
  Ks: 1.5e9
  F_L0: 600.0e3
  x_ref: 0.08206
  disturbance: {amplitudes: [6000.0, 2000.0], omegas: [2.5, 31.4]}
reference: {kind: scurve, x0: 0.08206, dx: 10.0e-6, t0: 1.0, T_r: 1.0}
metrics: {window: [3.0, null], settle_from: 2.0, band: 2.0e-6, motion: [1.0, 2.5], step: 10.0e-6}

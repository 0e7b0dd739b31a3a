# Strip entry and exit at a set gap on the loaded mill (issue 15; docs/controllers.md sec. 6).
# Plant scale: the paper's loaded case rolls at 600 kN against a 1.5 GN/m mill. Before the strip
# the cylinder holds the gap against a 50 kN threading force; the head end enters the bite at
# t = 1 s and the force rises by 550 kN over 40 ms (half-cosine: peak rate pi/2 x 550 kN / 40 ms
# = 21.6 MN/s, which takes 216 rad/s of pump speed for the oil's compression alone, 72 % of the
# 300 rad/s command limit); the tail leaves at t = 3 s and the force falls back over 40 ms.
# Metrics: peak deviation and recovery time to +-1 um after each edge (metrics.edges), max and
# rms over the whole run from 0.5 s.
scenario: {name: strip-entry, description: "strip enters the bite at 1 s (+550 kN in 40 ms) and leaves at 3 s; the gap is held"}
loop: {duration: 4.5}
run: {x0: 0.08206}
plant:
  Ks: 1.5e9
  F_L0: 50.0e3
  x_ref: 0.08206
  disturbance:
    strip: {force: 550.0e3, t_entry: 1.0, t_exit: 3.0, rise: 0.04, fall: 0.04}
reference: {kind: hold, x0: 0.08206}
# the bite's give is expected here (the pump is at its limit for ~40 ms, see docs/controllers.md
# sec. 6): the following-error supervision is widened to 0.3 mm for 0.3 s, still tripping a
# cylinder that does not come back
safety: {max_following_error: 3.0e-4, following_time: 0.3}
metrics: {window: [0.5, null], settle_from: 0.5, band: 1.0e-6, edges: [1.0, 3.0], recovery_band: 1.0e-6}
sensors:
  position_quantum: 1.0e-7
  position_noise: 5.0e-8
  pressure_noise: 1.0e4
model:
  mismatch: {sigma0: 0.7, Fc: 0.7, Fs: 0.7, sigma1: 0.5, sigma2: 0.75}

# The published ARC-LuGre (Wang et al. 2023) as corrected in docs/controllers.md sec. 2, with the
# reference defaults (k1 40, k2 2e5, k3 150, Gamma diag(1e17, 1e11, 1e11, 1e9), gamma 0.1, w3 0)
# and the kinematic ESO at 800 rad/s (400 lets the hydraulic mode grow in our sampled loop).
# Kept as published for comparison: tools/tune.py only confirmed the ESO choice (600-1000 alike).
controller:
  kind: arc_lugre_paper
  eso_omega: 800.0

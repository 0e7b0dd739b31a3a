# Tuned by tools/tune.py --controller arc_lugre --grid vel_blend_omega=10,20,40,80
# --grid kp_flow=130,160,200 --grid ki_flow=1e4,2e4,3e4 (cost 0.5293: mean of max + rms
# steady-state error in um over 4 scenarios x {nominal, experiment}; before the velocity blend
# 0.5656); Gamma[3] = 2e9 from the sweep in docs/controllers.md 2.10 (same cost, 3 seeds).
# robustness: worst max |e| 0.458 um under +-30 % model errors (A1 x0.7 on paper-sine).
controller:
  kind: arc_lugre
  kp_flow: 200.0
  eso_omega: 400.0
  k3s1: 10.0
  k2s1: 200000.0
  vel_blend_omega: 10.0
  Gamma: [1.0e17, 1.0e11, 1.0e11, 2.0e9]

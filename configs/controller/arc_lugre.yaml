# Tuned by tools/tune.py --controller arc_lugre (cost 0.5656: mean of max + rms
# steady-state error in um over 4 scenarios x {nominal, experiment});
# robustness: worst max |e| 0.300 um under +-30 % model errors.
controller:
  kind: arc_lugre
  kp_flow: 160.0
  eso_omega: 400.0
  k3s1: 10.0
  k2s1: 200000.0

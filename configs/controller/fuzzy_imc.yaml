# Tuned by tools/tune.py --controller fuzzy_imc (cost 0.5788: mean of max + rms
# steady-state error in um over 4 scenarios x {nominal, experiment});
# robustness: worst max |e| 0.400 um under +-30 % model errors.
controller:
  kind: fuzzy_imc
  lambda0: 0.003

# Tuned by tools/tune.py --controller fuzzy_imc (cost 0.5788: mean of max + rms
# steady-state error in um over 4 scenarios x {nominal, experiment});
# robustness: worst max |e| 0.400 um under +-30 % model errors.
# rejection: tuned by tools/tune.py --controller fuzzy_imc --addon rejection --passes 2 (cost 0.9913
# rejection: relative to the runs without it); other settings: the add-on's defaults.
controller:
  kind: fuzzy_imc
  lambda0: 0.003
  rejection:
    harm_lead: 0.0

# Tuned by tools/tune.py --controller pid (cost 0.5833: mean of max + rms
# steady-state error in um over 4 scenarios x {nominal, experiment});
# robustness: worst max |e| 0.578 um under +-30 % model errors (A1 x0.7 on paper-sine).
controller:
  kind: pid
  wc: 200.0

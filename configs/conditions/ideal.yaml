# Condition "ideal" (docs/controls.md 5.4, 1): exact model, no sensor noise, no quantisation.
# Overlay: agc-run --scenario paper-sine -c configs/conditions/ideal.yaml
sensors:
  position_quantum: 0.0
  position_noise: 0.0
  pressure_noise: 0.0
  pressure_bits: 32
model:
  mismatch: {}

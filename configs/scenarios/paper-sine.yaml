# The paper's low-speed tracking test (Wang et al. 2023, Sec. 6; docs/controls.md 5.1):
# xd = x0 + 2 mm sin(2t)(1 - exp(-0.01 t^3)), open gap (Ks = 0).
scenario: {name: paper-sine, description: "Paper sinusoid 2 mm at 2 rad/s, open gap"}
loop: {duration: 10.0}
run: {x0: 0.082}
plant: {Ks: 0.0, F_L0: 20.0e3}
reference: {kind: sine, x0: 0.082, amplitude: 0.002, omega: 2.0}
metrics: {window: [2.0, 10.0], settle_from: 0.0, band: 0.3e-6}

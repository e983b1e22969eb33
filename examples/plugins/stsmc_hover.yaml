# The 4 kg hover step of scenarios/hover.yaml (design model 2 kg: the paper's mass mismatch)
# flown by the paper's FOSMC and by the super-twisting SMC of the quadsim-stsmc plugin
# (pip install -e examples/plugins/quadsim-stsmc; see docs/controllers.md).
name: stsmc_hover
duration: 10.0
dt: 0.001
vehicle: paper_2kg
plant: {mass: 4.0}
trajectory:
  type: hover
  position: [0.0, 0.0, 2.0]
  step: {time: 2.0, position: [1.0, 0.0, 3.0], transition_time: 1.0}
controllers:
  - fosmc_paper
  # Levant's choice k1 = 1.5 sqrt(L), k2 = 1.1 L (the plugin's defaults, written out), with
  # L = 60 m/s^3 on z (the peak jerk 60 D/T^3 of this D = 1 m step over T = 1 s) and
  # L = 20 rad/s^3 on the attitude channels; lambda as FOSMC's, so the surfaces compare.
  - type: stsmc
    name: stsmc
    lambda: 5.0                                          # 1/s
    k1: {z: 11.6, roll: 6.71, pitch: 6.71, yaw: 6.71}    # m^1/2 s^-3/2 (z), rad^1/2 s^-3/2
    k2: {z: 66.0, roll: 22.0, pitch: 22.0, yaw: 22.0}    # m/s^3 (z), rad/s^3

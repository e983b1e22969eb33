# Robustness to the plant mass: FBL and FOSMC designed for 2 kg, flown with 1-6 kg.
#   quadsim sweep scenarios/sweeps/mass_uncertainty.yaml
# A PD-type FBL leaves the altitude error g (m/m_hat - 1) / Kp (docs/controllers.md), zero only
# at m = m_hat = 2 kg; FOSMC's fractional integral of the reaching law is meant to remove it.
sweep:
  name: mass_uncertainty
  params:
    mass: linspace(1.0, 6.0, 11)
name: mass_uncertainty
description: "plant mass 1-6 kg, design 2 kg; hover step response"
duration: 15.0      # s
dt: 0.001           # s
vehicle: paper_2kg
trajectory:
  type: hover
  position: [0.0, 0.0, 2.0]
  step: {time: 2.0, position: [1.0, 0.0, 3.0], transition_time: 1.0}
controllers: [fbl_paper, fosmc_paper]
output:
  decimation: 20

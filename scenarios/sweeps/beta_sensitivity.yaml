# Sensitivity of FOSMC to its fractional order beta (the paper's recommended study): settling,
# steady-state error and rejection of a force step, under the paper's 2 kg design / 4 kg plant
# mismatch. FBL is flown alongside as the reference (it does not depend on beta).
#   quadsim sweep scenarios/sweeps/beta_sensitivity.yaml
# The step response is measured on [2, 12) s; at 12 s a -8 N vertical force (20 % of the
# plant's weight) is switched on, and the steady-state error is taken over the last 10 % of
# the run (18-20 s), i.e. with the disturbance acting.
sweep:
  name: beta_sensitivity
  params:
    beta: linspace(0.05, 0.95, 19)
name: beta_sensitivity
description: "FOSMC beta from 0.05 to 0.95; 2 kg design, 4 kg plant; -8 N z force step at 12 s"
duration: 20.0      # s
dt: 0.001           # s
vehicle: paper_2kg
plant:
  mass: 4.0         # kg
trajectory:
  type: hover
  position: [0.0, 0.0, 2.0]
  step: {time: 2.0, position: [1.0, 0.0, 3.0], transition_time: 1.0}
disturbances:
  - {kind: step, target: force, axis: z, t_start: 12.0, magnitude: -8.0}   # N
controllers: [fbl_paper, fosmc_paper]
output:
  decimation: 20

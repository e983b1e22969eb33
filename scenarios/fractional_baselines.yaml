# The fractional-order baselines of issue 14 against their integer/plain counterparts on the
# hover step of all_controllers.yaml (2 kg design, 4 kg plant): PID vs FOPID (the same gains,
# lambda = mu = 0.9) and FOSMC vs fixed-time FOSMC (the same surface). docs/extensions.md.
#   quadsim run scenarios/fractional_baselines.yaml
name: fractional_baselines
duration: 10.0
dt: 0.001
vehicle: paper_2kg
plant: {mass: 4.0}
trajectory:
  type: hover
  position: [0.0, 0.0, 2.0]
  step: {time: 2.0, position: [1.0, 0.0, 3.0], transition_time: 1.0}
controllers:
  - pid
  - fopid
  - fosmc_paper
  - ft_fosmc

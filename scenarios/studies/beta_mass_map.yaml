# FOSMC's fractional order beta against the plant mass: a 20 x 20 map (issue 12).
#   quadsim sweep scenarios/studies/beta_mass_map.yaml
#   quadsim plot results/beta_mass_map-* --out docs/figures --metrics z_ss_error_abs,u1_chattering
# 2 kg design; the hover step of scenarios/sweeps/mass_uncertainty.yaml (1 m climb and 1 m in x
# at 2 s, 15 s). beta = 0, 0.05, ..., 0.95 (beta = 0 is classical SMC with the same gains),
# plant mass 1.2, 1.4, ..., 5.0 kg. The beta = 0.5 column at 2, 3, 4, 5 kg is the FOSMC row
# of mass_uncertainty. FBL does not depend on beta; it is flown at every point as the paired
# reference (paired.parquet: fosmc - fbl per point). Calm air: the map is deterministic.
sweep:
  name: beta_mass_map
  params:
    beta: linspace(0.0, 0.95, 20)   # -, FOSMC order on all four channels
    mass: linspace(1.2, 5.0, 20)    # kg, plant
name: beta_mass_map
description: "FOSMC beta 0-0.95 x plant mass 1.2-5 kg (design 2 kg); hover step response"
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

# CI comparison suite: the shortened paper square with the exact mass (plant = design = 2 kg).
# Both controllers should track the altitude closely; this guards the nominal behaviour.
name: ci_square_nominal
description: "CI: FBL vs FOSMC, design 2 kg, plant 2 kg (exact mass), shortened square at 7 m"
duration: 6.0       # s
dt: 0.001           # s
vehicle: paper_2kg
plant:
  mass: 2.0         # kg, exact: plant = design
trajectory:
  type: square
  altitude: 7.0     # m
  side: 2.0         # m
  t_climb: 1.0      # s
  hold: 3.0         # s
  smoothing: quintic
  transition_time: 1.5   # s
controllers:
  - fbl_paper
  - fosmc_paper
output:
  decimation: 10

# The paper's nominal case: the same square with the exact mass (plant = design = 2 kg).
# Compare with paper_square.yaml (plant mass 4 kg).
# The altitude (7 m) follows from the paper's FBL error 0.077 m = 1.1 %. The square is smoothed
# (minimum-jerk moves of 2 s) so that reference derivatives exist and thrusts stay physical;
# set smoothing: none for the ideal steps the paper's figures show.
name: paper_square_nominal
description: "FBL vs FOSMC with the exact mass (2 kg) on the square at 7 m"
duration: 60.0      # s
dt: 0.001           # s
vehicle: paper_2kg
plant:
  mass: 2.0         # kg, exact: plant = design
trajectory:
  type: square
  altitude: 7.0     # m
  side: 2.0         # m
  t_climb: 1.0      # s
  hold: 10.0        # s
  smoothing: quintic
  transition_time: 2.0   # s
controllers:
  - fbl_paper
  - fosmc_paper
output:
  decimation: 10

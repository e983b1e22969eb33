# The paper's headline experiment (Al-Qahtani et al., Drones 2025, sec. 5): the controllers are
# designed for m = 2 kg and flown with m = 4 kg on the square reference.
# The altitude (7 m) follows from the paper's FBL error 0.077 m = 1.1 %. The square is smoothed
# (minimum-jerk moves of 2 s) so that reference derivatives exist and thrusts stay physical;
# set smoothing: none for the ideal steps the paper's figures show.
name: paper_square_wind
description: "FBL vs FOSMC, 2 kg design, 4 kg plant, square at 7 m in moderate Dryden turbulence"
duration: 60.0      # s
dt: 0.001           # s
vehicle: paper_2kg
plant:
  mass: 4.0         # kg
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
seed: 1
wind:
  constant: [2.0, 0.0, 0.0]   # m/s mean wind; the turbulence's u axis points along it
  turbulence: {model: dryden, intensity: moderate}   # W20 = 30 kt, MIL-F-8785C low altitude

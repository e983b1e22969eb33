# What FOSMC's advantage is worth under each realisation of its fractional operators: the
# paper's headline case (paper_square: 2 kg design flown at 4 kg, square at 7 m, 60 s at 1 ms)
# with the paper's FOSMC alone, flown once per fractional method. The method is a setting of
# the whole batch, not a sweep parameter (its options differ per method), so the study is run
# by a script that flies this scenario under each method and writes the table and the figure:
#
#   python benchmarks/memory_realisation.py
#
# Methods (benchmarks/memory_realisation.py, VARIANTS): partitioned (exact GL), soe, window
# with 0.1, 1 and 10 s of memory, oustaloup with N = 2, 4, 8 on [1e-3, 1e3] rad/s (FOMCON's
# default band: it holds the 60 s run, 1/w_b = 1000 s, and the loop's ~10 rad/s with two
# decades to spare, below pi/dt = 3142 rad/s), plus refined_oustaloup N = 4 on the same band
# and oustaloup N = 4 on the narrower [1e-2, 1e2] to show the band's effect.
# Flown alone, this file is the exact-GL row.
name: memory_realisation
description: "paper_square (2 kg design, 4 kg plant) with FOSMC; one run per fractional method"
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
  - fosmc_paper
fractional:
  method: partitioned
output:
  decimation: 10

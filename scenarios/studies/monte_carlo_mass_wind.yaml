# Monte Carlo over the plant mass and the turbulence, with common random numbers (issue 12).
#   quadsim sweep scenarios/studies/monte_carlo_mass_wind.yaml
#   quadsim plot results/monte_carlo_mass_wind-* --out docs/figures
# The controllers are designed for 2 kg; draw i flies a plant of mass m_i ~ U(1.5, 5) kg in
# the Dryden turbulence of scenario seed i (sample_seeds), and FBL, FOSMC and robust FOSMC fly
# the same draw in the same wind, so FOSMC - FBL is a paired difference per draw. The mass
# draws come from the stream sweep.draws.mass of sweep seed 2025 (docs/random_streams.md).
# The altitude error is z_ss_error_abs, the mean |z - z_ref| over the last 10 % of the run
# (13.5-15 s), after the 1 m climb at 2 s. statistics.parquet: each controller's distribution
# (mean, 95 % t interval, 5/50/95 % percentiles); paired.parquet: FOSMC - FBL etc.
sweep:
  name: monte_carlo_mass_wind
  params:
    mass: uniform(1.5, 5.0)     # kg, plant; the design model stays at 2 kg
  samples: 1000
  seed: 2025                    # seed of the mass draws
  sample_seeds: true            # draw i flies scenario seed i: its own wind, shared by its controllers
  paired: [fosmc-fbl, robust_fosmc-fbl, robust_fosmc-fosmc]
name: monte_carlo_mass_wind
description: "plant mass ~ U(1.5, 5) kg (design 2 kg), 2 m/s wind + moderate Dryden turbulence; hover step; FBL, FOSMC, robust FOSMC"
duration: 15.0      # s
dt: 0.001           # s
seed: 0             # s0: draw i flies seed s0 + i
vehicle: paper_2kg
trajectory:
  type: hover
  position: [0.0, 0.0, 2.0]
  step: {time: 2.0, position: [1.0, 0.0, 3.0], transition_time: 1.0}
wind:
  constant: [2.0, 0.0, 0.0]                          # m/s; the turbulence's u axis points along it
  turbulence: {model: dryden, intensity: moderate}   # W20 = 30 kt, MIL-F-8785C low altitude
controllers:
  - fbl_paper
  - fosmc_paper
  # Robust FOSMC (paper sec. 4) with the mass bounds of the Monte Carlo range.
  - {type: robust_fosmc, name: robust_fosmc, beta: 0.5, lambda: 5.0, eta: 10.0, eta0: 0.5,
     bounds: {mass: [1.5, 5.0], inertia_scale: [0.8, 1.25]}}
output:
  decimation: 20

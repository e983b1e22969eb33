# Is FOSMC better than FBL once both are tuned? FBL (Kp, Kd tied across channels), PID, FOSMC and
# robust FOSMC are tuned with the same objective, constraints, robustness set, population, budget
# and seed, then every preset and tuned controller is flown on held-out masses and wind seeds.
#   quadsim tune scenarios/studies/tuned_comparison.yaml
# Design 2 kg; plant masses 1.5-5 kg; light Dryden turbulence and motion-capture-grade sensor
# noise (1 mm, 5 mm/s, 0.01 deg, 0.05 deg/s per sample: a tenth of all_controllers_sensors.yaml),
# one seed per member; a 1 m step in x and z at 1 s. Every candidate sees the same members,
# gusts and noise (common random numbers). The noise is what makes the search meaningful: with
# perfect measurements FBL's objective only falls as its gains rise (Kp = 1e4 beats 1e3 beats
# 1e2), so its best gains are whatever upper bound one sets; with noise, gains cost chattering.
# The chattering weight 0.005 makes both terms about equal for the FBL preset (z ITAE 0.89 m s^2,
# u1 chattering 166 N/s on this set).
study:
  name: tuned_comparison
  tune:
    objective: mean(z_itae) + 0.005 * mean(u1_chattering)
    constraints:
      - max(max_tilt_deg) <= 35   # the outer loops clip the tilt command at 30 deg; 5 deg for
                                  # the attitude loop (PID cannot stay below 30.01 deg here)
      - count(diverged) == 0
    robustness:
      params:
        mass: uniform(1.5, 5.0)     # kg
        seed: range(0, 8)           # turbulence and noise seed of each member
      mode: zip
      samples: 8
      seed: 1
      lhs: true                     # one mass in each eighth of 1.5-5 kg (8 plain draws left
                                    # 1.5-2 kg empty)
    population: 32
    budget: 10240                   # simulations: 40 generations x 32 candidates x 8 members
    seed: 0
    tol: 0.0                        # use the whole budget
  controllers:                      # preset -> tuned parameters and their bounds
    fbl_paper:
      kp: log(10, 10000)            # 1/s^2, every channel (tied)
      kd: log(2, 300)               # 1/s, every channel (tied)
    pid:
      kp: log(10, 10000)
      kd: log(2, 300)
      ki.z: log(1, 1000)            # 1/s^3, altitude integral
    fosmc_paper:
      beta: linear(0.05, 0.95)      # fractional order, every channel
      lambda: log(0.5, 50)          # 1/s
      eta: log(0.5, 100)            # 1/s
      k: log(0.05, 20)              # switching gain
    robust_fosmc:
      beta: linear(0.05, 0.95)
      lambda: log(0.5, 50)
      eta: log(0.5, 100)
      eta0: log(0.05, 10)           # reaching margin
  holdout:                          # not in the tuning set: other draws, other wind seeds
    params:
      mass: uniform(1.5, 5.0)
      seed: range(100, 116)
    mode: zip
    samples: 16
    seed: 2
name: tuned_comparison
description: "tuned FBL, PID, FOSMC, robust FOSMC; design 2 kg, plants 1.5-5 kg, wind, noise"
duration: 5.0       # s
dt: 0.002           # s
vehicle: paper_2kg
trajectory:
  type: hover
  position: [0.0, 0.0, 2.0]
  step: {time: 1.0, position: [1.0, 0.0, 3.0], transition_time: 1.0}
wind:
  turbulence: {intensity: light}
sensors:
  noise_std: {position: 0.001, velocity: 0.005, attitude: 0.0001745, rates: 0.0008727}
  delay: 0.004      # s, 2 samples
controllers: [fbl_paper, pid, fosmc_paper, robust_fosmc]

# Chattering, like for like: FOSMC against classical SMC with the same lambda, eta and k
# (FOSMC at beta = 0.5 vs SMC = FOSMC at beta = 0), plus SMC with its preset k = 5 and FBL.
# 2 kg design flown at 4 kg, 1 m step in x and z at 2 s. Compare the *_chattering metrics.
name: chattering_fosmc_vs_smc
duration: 10.0      # s
dt: 0.001           # s
vehicle: paper_2kg
plant: {mass: 4.0}  # kg
trajectory:
  type: hover
  position: [0.0, 0.0, 2.0]
  step: {time: 2.0, position: [1.0, 0.0, 3.0], transition_time: 1.0}
controllers:
  - fosmc_paper                                   # beta 0.5, lambda 5, eta 10, k 1
  - {preset: smc_classical, name: smc_k1, k: 1.0}  # same lambda, eta, k
  - {preset: smc_classical, name: smc_k5}          # the preset, k 5
  - fbl_paper

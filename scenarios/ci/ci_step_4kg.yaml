# CI comparison suite: the paper's headline case (design 2 kg, plant 4 kg), shortened to a
# hover at the paper's 7 m with a 1 m step in x at 1 s, 5 s in all (a few seconds of compute).
# The mass mismatch leaves FBL's PD altitude loop with the offset g (m/m_hat - 1) / Kp, about
# 0.098 m = 1.4 %; FOSMC's fractional sliding surface drives it far lower.
name: ci_step_4kg
description: "CI: FBL vs FOSMC, design 2 kg, plant 4 kg, hover at 7 m with a 1 m x step"
duration: 5.0       # s
dt: 0.001           # s
vehicle: paper_2kg
plant:
  mass: 4.0         # kg
trajectory:
  type: hover
  position: [0.0, 0.0, 7.0]
  step: {time: 1.0, position: [1.0, 0.0, 7.0], transition_time: 1.0}
controllers:
  - fbl_paper
  - fosmc_paper
output:
  decimation: 10

# CI comparison suite: hover at 7 m with the exact mass, then a -5 N vertical force step
# (a payload of about 0.5 kg hooked on at 1 s) held to the end of the 4 s run.
# A PD altitude loop keeps an offset F / (m_hat Kp); the fractional sliding mode rejects it.
name: ci_force_step
description: "CI: FBL vs FOSMC, hover at 7 m, -5 N force step in z at 1 s"
duration: 4.0       # s
dt: 0.001           # s
vehicle: paper_2kg
plant:
  mass: 2.0         # kg
trajectory:
  type: hover
  position: [0.0, 0.0, 7.0]
disturbances:
  - {kind: step, target: force, axis: z, magnitude: -5.0, t_start: 1.0}
controllers:
  - fbl_paper
  - fosmc_paper
output:
  decimation: 10

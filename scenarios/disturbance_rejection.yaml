# Disturbance rejection at hover: a -10 N vertical force step at 3 s (until 6 s) and a 1 - cos
# gust of 5 m/s along x at 7 s, with the paper's 2 kg design flown at 4 kg.
name: disturbance_rejection
duration: 10.0
dt: 0.001
vehicle: paper_2kg
plant: {mass: 4.0}
trajectory: {type: hover, position: [0.0, 0.0, 2.0]}
disturbances:
  - {kind: step, target: force, axis: z, magnitude: -10.0, t_start: 3.0, t_end: 6.0}
wind:
  gusts:
    - {t_start: 7.0, duration: 1.0, amplitude: [5.0, 0.0, 0.0]}
controllers:
  - fbl_paper
  - smc_classical
  - {type: pid, name: pid, kp: 100.0, kd: 20.0, ki: {z: 200.0, roll: 0.0, pitch: 0.0, yaw: 0.0},
     integral_limit: 40.0}
  - fosmc_paper
  - {type: adaptive_fosmc, name: adaptive_fosmc, beta: 0.5, lambda: 5.0, eta: 10.0, k: 1.0,
     gamma: 50.0, dead_zone: 0.005, k_max: 20.0}
  - {type: robust_fosmc, name: robust_fosmc, beta: 0.5, lambda: 5.0, eta: 10.0, eta0: 0.5,
     bounds: {mass: [1.5, 5.0], inertia_scale: [0.8, 1.25], force: 10.0}}

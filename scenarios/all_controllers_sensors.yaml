# all_controllers.yaml seen through imperfect sensors: the same six controllers and hover step
# (2 kg design, 4 kg plant), with white measurement noise (1 cm, 5 cm/s, 0.1 deg, 0.5 deg/s per
# sample), no bias and a 5 ms (5-sample) delay. Every controller sees the same noise.
name: all_controllers_sensors
duration: 10.0
dt: 0.001
vehicle: paper_2kg
plant: {mass: 4.0}
trajectory:
  type: hover
  position: [0.0, 0.0, 2.0]
  step: {time: 2.0, position: [1.0, 0.0, 3.0], transition_time: 1.0}
controllers:
  - fbl_paper
  - smc_classical
  - {type: pid, name: pid, kp: 100.0, kd: 20.0, ki: {z: 200.0, roll: 0.0, pitch: 0.0, yaw: 0.0},
     integral_limit: 40.0}
  - fosmc_paper
  - {type: adaptive_fosmc, name: adaptive_fosmc, beta: 0.5, lambda: 5.0, eta: 10.0, k: 1.0,
     gamma: 50.0, dead_zone: 0.005, k_max: 20.0}
  - {type: robust_fosmc, name: robust_fosmc, beta: 0.5, lambda: 5.0, eta: 10.0, eta0: 0.5,
     bounds: {mass: [1.5, 5.0], inertia_scale: [0.8, 1.25]}}
sensors:
  noise_std: {position: 0.01, velocity: 0.05, attitude: 0.001745, rates: 0.008727}
  delay: 0.005

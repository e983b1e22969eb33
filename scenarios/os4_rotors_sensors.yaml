# The OS4 airframe (configs/vehicles/os4.yaml) with every hardware block on: rotors (mixer,
# speed saturation at 400 rad/s, 20 ms motor lag, gyroscopic term) and sensors (white noise of
# 1 cm, 5 cm/s, 0.1 deg, 0.5 deg/s per sample, a 5 ms delay), flying a 1 m step in x and z.
# All four baselines and the paper's FOSMC, as one compiled batch.
name: os4_rotors_sensors
duration: 10.0
dt: 0.001
seed: 11
vehicle: os4
trajectory:
  type: hover
  position: [0.0, 0.0, 1.0]
  step: {time: 1.0, position: [1.0, 0.0, 2.0], transition_time: 1.0}
rotors: {enabled: true, max_speed: 400.0, time_constant: 0.02}
sensors:
  noise_std: {position: 0.01, velocity: 0.05, attitude: 0.001745, rates: 0.008727}
  delay: 0.005
controllers:
  - fbl_paper
  - smc_classical
  - pid
  - fosmc_paper
  - robust_fosmc

# Rotor saturation: the OS4 airframe (configs/vehicles/os4.yaml) with a low top rotor speed,
# climbing 1 m in 0.5 s. Hover needs omega = sqrt(m g / 4 b) = 225.7 rad/s; omega_max = 250 rad/s
# leaves a thrust margin of (250/225.7)^2 = 1.23, so the climb's thrust peak (about 3.4 m g
# without rotor limits) and the brake after it (thrust below zero) clip the rotors.
# omega_max and tau_m are chosen to saturate, not taken from the OS4 motors.
name: rotor_saturation
duration: 5.0
dt: 0.001
vehicle: os4
trajectory:
  type: hover
  position: [0.0, 0.0, 1.0]
  step: {time: 1.0, position: [0.0, 0.0, 2.0], transition_time: 0.5}
rotors: {enabled: true, max_speed: 250.0, time_constant: 0.02}
controllers:
  - fbl_paper
  - smc_classical
  - {type: pid, name: pid, kp: 100.0, kd: 20.0, ki: {z: 200.0, roll: 0.0, pitch: 0.0, yaw: 0.0},
     integral_limit: 40.0}
  - fosmc_paper

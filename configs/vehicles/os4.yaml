# Small airframe with full rotor data: the EPFL OS4 quadrotor. How each parameter enters the
# model: docs/model.md (rotor inertia Jr, gyroscopic term) and docs/extensions.md (mixer: thrust
# coefficient b, torque coefficient d, arm length l).
#
# Provenance, value by value:
# * mass, inertia, rotor_inertia, arm_length, thrust_coeff, torque_coeff - UNVERIFIED. Attributed
#   to S. Bouabdallah, "Design and control of quadrotors with application to autonomous flying",
#   PhD thesis, EPFL, 2007 (and Bouabdallah & Siegwart, ICRA 2005/2007), as recalled in the
#   project's design note: m = 0.65 kg, Ix = Iy = 7.5e-3, Iz = 1.3e-2 kg m^2, Jr = 6e-5 kg m^2,
#   l = 0.23 m, b = 3.13e-5 N s^2, d = 7.5e-7 N m s^2. The values below equal that note; they
#   were not read off the thesis (which of its tables holds them is not known), and no copy of
#   it is available here to re-check them. The seed paper (Al-Qahtani et al., Drones 2025) does
#   not use this vehicle, so it cannot confirm them either.
# * drag, rot_drag - ASSUMED, not from any source: small values of the same order as the 2 kg set.
# * gravity 9.81 - standard gravity (the model's default), not a source value.
# (The source field below is kept as it was: it is part of every scenario's fingerprint, which
# also seeds the random streams, so rewording it would change results of noisy scenarios.)
name: os4
source: "Bouabdallah 2007, EPFL thesis (recalled, not re-checked); drag values assumed"
mass: 0.65           # kg
inertia: [7.5e-3, 7.5e-3, 1.3e-2]   # kg m^2
drag: 0.01           # N s/m (assumed)
rot_drag: 0.0012     # N m s/rad (assumed)
rotor_inertia: 6.0e-5  # kg m^2
arm_length: 0.23     # m
thrust_coeff: 3.13e-5  # N s^2, thrust per rotor = b w^2
torque_coeff: 7.5e-7   # N m s^2, drag torque per rotor = d w^2
gravity: 9.81        # m/s^2

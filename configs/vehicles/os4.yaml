# Small airframe with full rotor data: the EPFL OS4 quadrotor.
# S. Bouabdallah, "Design and control of quadrotors with application to autonomous flying",
# PhD thesis, EPFL, 2007 (and Bouabdallah & Siegwart, ICRA 2005/2007).
# Numbers as listed in ../shared/design/model.md; recalled, not re-checked against the thesis.
# Drag coefficients are not part of that list; small values of the same order as the 2 kg set
# are used and marked as assumptions.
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

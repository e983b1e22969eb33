# Default airframe of the seed paper's experiments (design mass 2 kg). How each parameter enters
# the model (drag on the air-relative velocity, per-axis rotational drag): docs/model.md.
#
# Provenance, value by value:
# * mass 2.0 kg - CHECKED against the seed paper, F. M. Al-Qahtani et al., "Robust FOSMC of a
#   Quadrotor in the Presence of Parameter Uncertainty", Drones 2025, 9, 303, Section 5.1.2: "it
#   was considered as 2 kg in the control design" (and flown at 4 kg: that is plant.mass in the
#   scenarios, not part of this preset). The paper's equations use m, Ix, Iy, Iz and a
#   translational drag K_t (Section 3, outer loop), but it publishes no value for any parameter
#   except the mass: it has no parameter table.
# * inertia, drag, rot_drag, arm_length, gravity - UNVERIFIED. Attributed to the 2 kg set of
#     R. Xu and U. Ozguner, "Sliding mode control of a quadrotor helicopter", Proc. 45th IEEE
#     Conference on Decision and Control, 2006, and
#     E.-H. Zheng, J.-J. Xiong, J.-L. Luo, "Second order sliding mode control for a quadrotor
#     UAV", ISA Transactions 53 (2014) 1350-1356,
#   as recalled in the project's design note (not read off either paper; which of the two gives
#   which value, and in which table, is not known). The seed paper cites Zheng et al. as its
#   [29] ("a second-order sliding mode controller (SOSMC) for a small quadrotor"); its reference
#   list is not in the copy we have, so even those bibliographic details are unverified. No copy
#   of either paper is available here, so none of these numbers has been re-checked.
# * rotor_inertia 0 - not a source value: this model has no rotors (the paper's neither), so the
#   gyroscopic term is off.
# (The source field below is kept as it was: it is part of every scenario's fingerprint, which
# also seeds the random streams, so rewording it would change results of noisy scenarios.)
name: paper_2kg
source: "Xu & Ozguner 2006; Zheng, Xiong & Luo 2014 (recalled, not re-checked)"
mass: 2.0            # kg
inertia: [1.2416, 1.2416, 2.4832]   # kg m^2
drag: 0.01           # N s/m, translational (each axis)
rot_drag: 0.012      # N m s/rad, rotational (each axis)
rotor_inertia: 0.0   # kg m^2 (no rotor model)
arm_length: 0.2      # m
gravity: 9.8         # m/s^2 (unverified: the value attributed to those papers)

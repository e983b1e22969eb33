# Default airframe of the seed paper's experiments (design mass 2 kg).
# The paper (Al-Qahtani et al., Drones 2025, 9, 303) publishes no parameter table. This set is the
# one widely reused in the sliding-mode quadrotor literature:
#   R. Xu and U. Ozguner, "Sliding mode control of a quadrotor helicopter", Proc. 45th IEEE CDC,
#   2006; and E.-H. Zheng, J.-J. Xiong, J.-L. Luo, "Second order sliding mode control for a
#   quadrotor UAV", ISA Transactions 53 (2014) 1350-1356 (cited by the seed paper as [29]).
# The numbers are recalled from those papers (via ../shared/design/model.md), not re-checked
# against the originals here. The paper's model has no rotor data, so the rotor fields are absent.
name: paper_2kg
source: "Xu & Ozguner 2006; Zheng, Xiong & Luo 2014 (recalled, not re-checked)"
mass: 2.0            # kg
inertia: [1.2416, 1.2416, 2.4832]   # kg m^2
drag: 0.01           # N s/m, translational (each axis)
rot_drag: 0.012      # N m s/rad, rotational (each axis)
rotor_inertia: 0.0   # kg m^2 (no rotor model)
arm_length: 0.2      # m
gravity: 9.8         # m/s^2, as used in those papers

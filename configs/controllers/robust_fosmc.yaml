# FOSMC with its switching gain derived every sample from declared uncertainty bounds (the
# paper's sec. 4, quadsim/controllers/robust.py): the surface and reaching gains of
# fosmc_paper, a reaching margin eta0 = 0.5 and plant masses of 1.5-5 kg, inertias 0.8-1.25x
# the design's. As in scenarios/all_controllers.yaml; chosen once, not tuned.
type: robust_fosmc
name: robust_fosmc
beta: 0.5
lambda: 5.0
eta: 10.0
eta0: 0.5
bounds: {mass: [1.5, 5.0], inertia_scale: [0.8, 1.25]}
outer: {kp: 1.0, kd: 2.0, tilt_limit_deg: 30.0, filter_bandwidth: 40.0}

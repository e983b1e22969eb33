# FOSMC with an adapted switching gain (quadsim/controllers/robust.py): the surface and
# reaching gains of fosmc_paper, k(0) = 1 adapted at gamma = 50 outside a 0.005 dead zone and
# projected onto [0, 20]. As in scenarios/all_controllers.yaml; chosen once, not tuned.
type: adaptive_fosmc
name: adaptive_fosmc
beta: 0.5
lambda: 5.0
eta: 10.0
k: 1.0
gamma: 50.0
dead_zone: 0.005
k_max: 20.0
outer: {kp: 1.0, kd: 2.0, tilt_limit_deg: 30.0, filter_bandwidth: 40.0}

# Fixed-time FOSMC (quadsim/controllers/fixed_time.py): the fosmc_paper surface (beta = 0.5,
# lambda = 5) with Polyakov's fixed-time reaching law k1 |S|^a sgn S + k2 |S|^b sgn S,
# a = 1/2, b = 3/2, k1 = k2 = 5, whose reaching time is at most pi / sqrt(k1 k2) = 0.63 s from
# any initial error (recorded as the diagnostics t_ft_*), plus fosmc_paper's switching term
# k = 1 for robustness to a matched disturbance. Chosen once, not tuned.
type: ft_fosmc
name: ft_fosmc
beta: 0.5        # fractional order, all channels
lambda: 5.0      # 1/s, sliding surface slope
k1: 5.0          # gain of |S|^a sgn S
k2: 5.0          # gain of |S|^b sgn S
a: 0.5
b: 1.5
eta: 0.0         # 1/s
k: 1.0           # switching gain
switching: sign
outer: {kp: 1.0, kd: 2.0, tilt_limit_deg: 30.0, filter_bandwidth: 40.0}

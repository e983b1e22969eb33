# Classical integer-order sliding mode control, S = e_dot + lambda e (FOSMC at beta = 0).
type: smc
name: smc
lambda: 5.0
eta: 10.0
k: 5.0
switching: sign
outer: {kp: 1.0, kd: 2.0, tilt_limit_deg: 30.0, filter_bandwidth: 40.0}

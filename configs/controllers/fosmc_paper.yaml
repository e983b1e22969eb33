# Fractional-order sliding mode control (the paper's law, docs/model.md).
# The paper publishes no gains. Chosen once from a coarse grid (beta in {0.3, 0.5, 0.7},
# lambda in {2, 5}, eta in {5, 10}, k in {1, 5}) on a shortened 2 kg -> 4 kg square, for a small
# steady-state error without the input chattering that k = 5 brings; see docs/model.md.
type: fosmc
name: fosmc
beta: 0.5        # fractional order, all channels
lambda: 5.0      # 1/s, sliding surface slope
eta: 10.0        # 1/s, proportional reaching gain
k: 1.0           # switching gain
switching: sign
outer: {kp: 1.0, kd: 2.0, tilt_limit_deg: 30.0, filter_bandwidth: 40.0}

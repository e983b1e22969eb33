# Fractional-order PID baseline, PI^lambda D^mu (quadsim/controllers/fopid.py), with the PID
# preset's gains (configs/controllers/pid.yaml: altitude and attitude critically damped at
# 10 rad/s as integer PID, kp = 100 1/s^2, kd = 20, an altitude integral ki = 200 clamped at
# 40 m/s^2) and orders lambda = mu = 0.9, a common starting point of FOPID tuning studies.
# Chosen once, not tuned: at lambda = mu = 1 this is exactly the pid preset.
type: fopid
name: fopid
kp: 100.0        # 1/s^2
kd: 20.0         # s^(mu-2)
ki: {z: 200.0, roll: 0.0, pitch: 0.0, yaw: 0.0}   # s^-(2+lambda)
i_order: 0.9     # lambda
d_order: 0.9     # mu
integral_limit: 40.0   # m/s^2 (z), rad/s^2
outer: {kp: 1.0, kd: 2.0, tilt_limit_deg: 30.0, filter_bandwidth: 40.0}

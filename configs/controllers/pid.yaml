# Cascaded PID baseline with clamping anti-windup (quadsim/controllers/pid.py).
# Gains as in scenarios/all_controllers.yaml: altitude and attitude critically damped at
# 10 rad/s (kp = 100 1/s^2, kd = 20 1/s), an altitude integral (ki = 200 1/s^3) that removes a
# mass mismatch, clamped at 40 m/s^2 of integral acceleration. Chosen once, not tuned.
type: pid
name: pid
kp: 100.0
kd: 20.0
ki: {z: 200.0, roll: 0.0, pitch: 0.0, yaw: 0.0}
integral_limit: 40.0
outer: {kp: 1.0, kd: 2.0, tilt_limit_deg: 30.0, filter_bandwidth: 40.0}

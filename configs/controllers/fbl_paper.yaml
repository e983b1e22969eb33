# Feedback linearization as the paper's baseline: PD virtual inputs (no integral action), so a
# mass mismatch leaves the altitude error g (m/m_hat - 1) / Kp.
# The paper publishes no gains. These were chosen once, not tuned to its digits: every channel
# critically damped at 10 rad/s (Kp = w^2, Kd = 2 w) on the design model.
type: fbl
name: fbl
kp: {z: 100.0, roll: 100.0, pitch: 100.0, yaw: 100.0}   # 1/s^2
kd: {z: 20.0, roll: 20.0, pitch: 20.0, yaw: 20.0}       # 1/s
ki: 0.0
outer: {kp: 1.0, kd: 2.0, tilt_limit_deg: 30.0, filter_bandwidth: 40.0}

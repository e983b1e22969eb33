# expect: controllers[0].kp.z
name: bad
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [{preset: fbl_paper, kp: {z: .nan, roll: 100, pitch: 100, yaw: 100}}]

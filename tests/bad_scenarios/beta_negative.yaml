# expect: controllers[0].beta.roll
# allowed: 0 <= beta < 1
name: bad
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [{preset: fosmc_paper, beta: {z: 0.5, roll: -0.2, pitch: 0.5, yaw: 0.5}}]

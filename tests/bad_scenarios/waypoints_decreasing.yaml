# expect: trajectory.waypoints
name: bad
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: waypoints, waypoints: [[0, 0, 0, 1], [2, 1, 0, 1], [1, 1, 1, 1]]}
controllers: [fbl_paper]

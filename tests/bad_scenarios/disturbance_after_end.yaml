# expect: disturbances[0].t_start
name: bad
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
disturbances: [{kind: step, target: force, axis: x, magnitude: 1.0, t_start: 5.0}]
controllers: [fbl_paper]

# expect: disturbances[0].axis
# allowed: 'x'
name: bad
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
disturbances: [{kind: step, target: force, axis: w, magnitude: 1.0}]
controllers: [fbl_paper]

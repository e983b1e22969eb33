# expect: trajectory.type
# allowed: hover
name: bad
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: spiral, radius: 2}
controllers: [fbl_paper]

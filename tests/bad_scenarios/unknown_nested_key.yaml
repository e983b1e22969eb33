# expect: trajectory.positon
# allowed: position
name: bad
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, positon: [0, 0, 2]}
controllers: [fbl_paper]

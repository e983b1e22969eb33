# expect: vehicle
# allowed: paper_2kg
name: bad
duration: 1.0
dt: 0.01
vehicle: paper_3kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [fbl_paper]

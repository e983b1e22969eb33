# expect: dt
name: bad
duration: 1.0
dt: 0.0
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [fbl_paper]

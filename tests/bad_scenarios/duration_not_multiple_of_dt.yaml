# expect: duration
name: bad
duration: 1.0005
dt: 0.001
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [fbl_paper]

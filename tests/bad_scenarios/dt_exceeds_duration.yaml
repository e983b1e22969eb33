# expect: dt
name: bad
duration: 0.05
dt: 0.1
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [fbl_paper]

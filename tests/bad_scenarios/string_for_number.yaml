# expect: duration
name: bad
duration: "one second"
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [fbl_paper]

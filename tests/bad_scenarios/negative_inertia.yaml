# expect: vehicle.inertia
name: bad
duration: 1.0
dt: 0.01
vehicle: {preset: paper_2kg, inertia: [1.2, -1.2, 2.4]}
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [fbl_paper]

# expect: plant.mass_scale
name: bad
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
plant: {mass: 4.0, mass_scale: 2.0}
controllers: [fbl_paper]

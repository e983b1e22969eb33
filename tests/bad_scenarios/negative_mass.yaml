# expect: vehicle.mass
# allowed: [1e-3, 1000]
name: bad
duration: 1.0
dt: 0.01
vehicle: {mass: -2.0, inertia: [1.2, 1.2, 2.4]}
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [fbl_paper]

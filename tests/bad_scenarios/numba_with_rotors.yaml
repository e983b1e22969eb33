# expect: backend
name: nb
duration: 1.0
vehicle: os4
rotors: {enabled: true, max_speed: 400}
trajectory: {type: hover, position: [0, 0, 1]}
controllers: [fbl_paper]
backend: numba

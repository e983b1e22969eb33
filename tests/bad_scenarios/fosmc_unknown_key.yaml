# expect: controllers[0].gain_typo
# allowed: keys beta, boundary_layer, eta, k, lambda, name
# The keys of the FOSMC spec, not those of the union's first member (FBL: kd, ki, kp).
name: fosmc_typo
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers:
  - {preset: fosmc_paper, gain_typo: 3}

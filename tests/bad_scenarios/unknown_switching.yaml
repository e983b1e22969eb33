# expect: controllers[0].switching
# allowed: sat
name: bad
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [{preset: smc_classical, switching: signum}]

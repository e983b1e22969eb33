# expect: controllers[0].beta
# allowed: 0 <= beta < 1
name: bad
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [{preset: fosmc_paper, beta: 1.0}]

# expect: line 11, column 5
# allowed: each key once per mapping
name: dup_beta
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers:
  - preset: fosmc_paper
    beta: 0.5
    beta: 0.7

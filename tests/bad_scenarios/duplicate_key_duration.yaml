# expect: line 6, column 1
# allowed: each key once per mapping
name: dup
duration: 1.0
dt: 0.01
duration: 2.0
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [fbl_paper]

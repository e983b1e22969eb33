# expect: trajectory
name: bad
duration: 1.0
dt: 0.01
vehicle: paper_2kg
controllers: [fbl_paper]

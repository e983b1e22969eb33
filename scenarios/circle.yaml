# A horizontal circle of 2 m radius at 5 m, 10 s per revolution, entered smoothly from rest.
name: circle
duration: 30.0
dt: 0.001
vehicle: paper_2kg
plant: {mass: 4.0}
initial: {position: [2.0, 0.0, 5.0]}
trajectory:
  type: circle
  radius: 2.0
  period: 10.0
  altitude: 5.0
  ramp_time: 4.0
controllers: [fbl_paper, fosmc_paper]

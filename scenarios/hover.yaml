# A short hover with a 1 m step in x and z: a quick look at each controller's step response
# under the paper's 2 kg -> 4 kg mass mismatch.
name: hover
duration: 10.0
dt: 0.001
vehicle: paper_2kg
plant: {mass: 4.0}
trajectory:
  type: hover
  position: [0.0, 0.0, 2.0]
  step: {time: 2.0, position: [1.0, 0.0, 3.0], transition_time: 1.0}
controllers: [fbl_paper, fosmc_paper]

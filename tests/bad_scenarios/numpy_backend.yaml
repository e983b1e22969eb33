# expect: backend
# The numpy loop is the test suite's oracle now; a scenario cannot ask for it.
name: np
duration: 1.0
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 1]}
controllers: [fbl_paper]
backend: numpy

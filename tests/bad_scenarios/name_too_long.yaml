# expect: name
# allowed: at most 100 characters
# 250 characters: with the hash suffix, longer than a file name may be.
name: nnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnnn
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [fbl_paper]

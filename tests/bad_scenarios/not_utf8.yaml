# expect: line 2, column 42
# A Latin-1 file (as some editors save): é is not UTF-8.
name: café
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
controllers: [fbl_paper]

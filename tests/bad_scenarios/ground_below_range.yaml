# expect: ground.height
# allowed: [-10000, 10000]
name: bad
duration: 1.0
dt: 0.01
vehicle: paper_2kg
trajectory: {type: hover, position: [0, 0, 2]}
ground: {enabled: true, height: -20000.0}
controllers: [fbl_paper]

# Point-to-point reach: the right hand goes from home (arm hanging) to a point in front of
# the chest, in a straight line. The smallest complete problem; every other key has a default.
name: reach
chain: right                 # waist + right arm, 7 joints
waypoints:
  - position: [0.40, -0.25, 1.05]   # m, robot base frame (x forward, y left, z up)
    segment: line
timing:
  method: toppra
output:
  frames: 6
seed: 1

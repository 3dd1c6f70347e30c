# A reach over a box standing on a table to a point behind it. The straight joint move from
# the start would put the hand through the box; the joint segment is planned around it
# (OMPL RRTConnect, then shortcut and smoothed), every piece of it proved to keep the margin.
name: over_box
chain: right
start: {right_shoulder_a: -20}      # deg
obstacles:                          # poses in the robot base frame (m)
  - {name: table, type: box, size: [0.50, 0.80, 0.04], xyz: [0.55, -0.20, 0.70]}
  - {name: box, type: box, size: [0.08, 0.25, 0.16], xyz: [0.38, -0.25, 0.80]}
waypoints:
  - position: [0.50, -0.25, 0.80]   # behind the box, 6 cm above the table
    segment: joint
timing:
  method: toppra
seed: 1

# A pick from a shelf: a box open towards the robot (bottom, top, two sides and a back, 2 cm
# boards; the opening 18 cm high). The hand goes to the opening with a joint-space move, then
# in and out along a straight line; the QP keeps the forearm and the hand clear of the boards.
name: shelf_pick
chain: right
start: {right_shoulder_a: -20}      # deg
obstacles:                          # the shelf: inside x 0.40-0.72, y -0.40..-0.10, z 1.00-1.18 m
  - {name: shelf_bottom, type: box, size: [0.32, 0.34, 0.02], xyz: [0.56, -0.25, 0.99]}
  - {name: shelf_top, type: box, size: [0.32, 0.34, 0.02], xyz: [0.56, -0.25, 1.19]}
  - {name: shelf_right, type: box, size: [0.32, 0.02, 0.18], xyz: [0.56, -0.41, 1.09]}
  - {name: shelf_left, type: box, size: [0.32, 0.02, 0.18], xyz: [0.56, -0.09, 1.09]}
  - {name: shelf_back, type: box, size: [0.02, 0.34, 0.22], xyz: [0.73, -0.25, 1.09]}
waypoints:
  - position: [0.30, -0.25, 1.09]   # in front of the opening
    segment: joint
  - position: [0.62, -0.25, 1.09]   # inside, 10 cm from the back
    segment: line
  - position: [0.30, -0.25, 1.09]   # back out
    segment: line
timing:
  method: toppra
seed: 1

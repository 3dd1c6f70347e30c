# Both hands to either side of a box in front of the chest (a two-handed grasp): joint moves
# to the sides, then straight in to 2 cm from its faces. The arms keep the margin from the
# box, the body and each other (without avoidance the forearms come within 4 mm of the torso).
name: two_hand_grasp
hands: both
start: {right_shoulder_a: -20, left_shoulder_a: 20}   # deg
obstacles:
  - {name: box, type: box, size: [0.14, 0.16, 0.14], xyz: [0.45, 0.0, 1.05]}
waypoints:
  right:
    - {position: [0.42, -0.26, 1.05], segment: joint}
    - {position: [0.45, -0.13, 1.05], segment: line}
  left:
    - {position: [0.42, 0.26, 1.05], segment: joint}
    - {position: [0.45, 0.13, 1.05], segment: line}
timing:
  method: toppra
seed: 1

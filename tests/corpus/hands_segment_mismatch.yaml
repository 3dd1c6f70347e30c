name: hands_segment_mismatch
hands: both
waypoints:
  right:
    - position: [0.35, -0.25, 1.05]
    - position: [0.38, -0.08, 1.20]
  left:
    - position: [0.35, 0.25, 1.05]
    - position: [0.38, 0.08, 1.20]
      segment: joint

# A minimum-time joint move around a post (timing.method optimal, the free-path CasADi
# optimization). The hand starts in front of the right shoulder, right of a post standing in
# front of the body, and goes to the point left of it. The straight joint move puts the hand
# through the post (20 mm deep); the path stage plans around it (OMPL RRTConnect), and the
# optimization, warm-started from that move, keeps smooth clearance constraints for the near
# pairs (segment-segment distances of the capsules, within 1e-9 m of coal's). Without them
# the minimum-time move cuts through the post: the forearm 26 mm inside it (exit 3).
name: around_post
chain: right
start: {right_shoulder_a: -17, right_shoulder_b: -3.9, right_elbow_a: -2.65, right_elbow_b: -70}  # deg
obstacles:                          # in the robot base frame (m)
  - {name: post, type: capsule, radius: 0.03, from: [0.45, -0.20, 0.80], to: [0.45, -0.20, 1.25]}
waypoints:
  - position: [0.45, -0.06, 1.00]   # left of the post, the start's hand is at y = -0.34
    segment: joint
timing:
  method: optimal                   # minimum time, free joint path, 30 intervals
seed: 1

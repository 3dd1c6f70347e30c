# Pouring with the left hand: the hand holds a cup (fingers forward, thumb up, palm toward the
# body), turns 100 deg about the forearm to pour while the cup stays where it is, and turns
# back. Each turn is a segment that only rotates the hand (same position, orientation by
# slerp: a rotation about the fingers axis). Per-axis tolerances: the fingers' direction
# within 0.5 deg, the rotation about them within 2 deg.
name: pour_left
chain: left
waypoints:
  - position: [0.45, 0.32, 1.05]
    orientation: {quat: [0.0, -0.707107, 0.0, -0.707107]}   # fingers +x, thumb up (+z)
    segment: joint
  - position: [0.45, 0.32, 1.05]                             # pour: 100 deg about the forearm
    orientation: {quat: [0.541675, 0.454519, 0.541675, 0.454519]}
  - position: [0.45, 0.32, 1.05]                             # back upright
    orientation: {quat: [0.0, -0.707107, 0.0, -0.707107]}
path:
  tolerance: {position: 0.001, orientation_deg: 0.5, roll_deg: 2.0}
timing:
  method: toppra
seed: 2

# Waving: the right hand rises beside the head (joint-space move), then swings left and right
# three times in straight lines with the upper arm raised. Arm only (5 joints, waist still).
# Jerk-limited timing (CasADi), so the swings start and stop smoothly.
name: wave
chain: right_arm
waypoints:
  - position: [0.22, -0.60, 1.76]   # hand raised beside the head
    segment: joint
  - position: [0.15, -0.45, 1.78]
  - position: [0.22, -0.68, 1.72]
  - position: [0.15, -0.45, 1.78]
  - position: [0.22, -0.68, 1.72]
  - position: [0.15, -0.45, 1.78]
  - position: [0.22, -0.60, 1.76]
limits:
  velocity_scale: 0.8
  acceleration_scale: 0.8
timing:
  method: casadi      # jerk-limited on the fixed path (the hand keeps to the lines)
  grid_points: 100
path:
  tolerance: {position: 0.002, orientation_deg: 1.0}
seed: 2

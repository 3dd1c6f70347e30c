# Must fail (exit code 1) when planned: the right arm is stretched out sideways, horizontal,
# and held there. Gravity alone needs about 13.5 N m at the shoulder; with torque_scale 0.2
# the shoulder may give only 8 N m, so no trajectory can hold the pose. The file itself is
# well-formed and every waypoint is in reach, so `armplan validate` accepts it; the timing
# stage must refuse it with an InfeasibleError naming the joint and the torque.
name: fail_torque
chain: right_arm
waypoints:
  - position: [0.10, -0.95, 1.40]   # arm out to the side, nearly horizontal
    segment: joint
  - position: [0.10, -0.95, 1.45]   # small lift: the hold continues
limits:
  torque_scale: 0.2
timing:
  method: toppra
seed: 8

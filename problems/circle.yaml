# Drawing a circle of radius 0.10 m in front of the chest, in the vertical y-z plane at
# x = 0.40 m: a straight line to the top of the circle, then one full-turn arc about the
# horizontal axis through its centre (position omitted: it is where the arc ends).
name: circle
chain: right
waypoints:
  - position: [0.40, -0.15, 1.25]   # top of the circle
  - segment: arc
    center: [0.40, -0.15, 1.15]     # m, a point on the arc's axis
    normal: [1.0, 0.0, 0.0]         # axis along x: the circle lies in the y-z plane
    angle_deg: 360                  # full turn, right-handed about +x
path:
  tolerance: {position: 0.001, orientation_deg: 0.5}
timing:
  method: toppra
  grid_points: 600
output:
  frames: 12
# The right arm starts abducted 20 deg (out to the side): from the arm hanging at home the
# path follower brings the elbow into the chest (armplan's collision check found the upper
# arm and forearm up to 53 mm inside the torso); from this start the elbow stays outside.
start: {right_shoulder_a: -20}           # deg
seed: 3

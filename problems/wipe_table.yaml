# Wiping a counter with the palm flat on it: the right hand's palm faces down (an axis target:
# the palm normal points along -z, the rotation about it is free, so the hand may turn as it
# sweeps), in back-and-forth strokes at a constant height of 1.0 m. The 7-joint chain leans
# the waist to bring the shoulder down; the 5-DOF arm alone can hold the palm flat only where
# its elbow can come down to the hand's height (hands above ~1.11 m here).
name: wipe_table
chain: right
waypoints:
  - position: [0.40, -0.10, 1.00]     # first stroke starts near the middle
    orientation: {palm: [0, 0, -1]}   # palm down; rotation about the palm normal free
    segment: joint
  - position: [0.40, -0.38, 1.00]     # stroke outward
    orientation: {palm: [0, 0, -1]}
  - position: [0.48, -0.38, 1.00]     # shift forward
    orientation: {palm: [0, 0, -1]}
  - position: [0.48, -0.10, 1.00]     # stroke back
    orientation: {palm: [0, 0, -1]}
path:
  tolerance: {position: 0.001, orientation_deg: 1.0}   # the palm normal within 1 deg
timing:
  method: toppra
seed: 3

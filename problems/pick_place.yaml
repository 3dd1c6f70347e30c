# Pick and place with the hand's orientation held: approach the object from 10 cm above,
# descend, lift, carry it 24 cm to the left, put it down and retreat. The 7-joint chain
# (waist + arm) is needed for orientation targets. The poses are forward-kinematics poses of
# configurations inside the joint limits, so every target is reachable.
name: pick_place
chain: right
payload_kg: 0.3                        # the object, once held (the planner models it)
waypoints:
  - position: [0.391, -0.3048, 1.0894]   # above the object
    orientation: {quat: [0.1764, 0.477, 0.801, 0.3158]}
    segment: joint
  - position: [0.391, -0.3048, 0.9894]   # pick
    orientation: {quat: [0.1764, 0.477, 0.801, 0.3158]}
    tolerance: {position: 0.0005, orientation_deg: 0.5}
  - position: [0.391, -0.3048, 1.0894]   # lift
    orientation: {quat: [0.1764, 0.477, 0.801, 0.3158]}
  - position: [0.3858, -0.0655, 1.0995]  # carry, turning the hand
    orientation: {quat: [0.0573, -0.3986, -0.8187, -0.4093]}
  - position: [0.3858, -0.0655, 0.9995]  # place
    orientation: {quat: [0.0573, -0.3986, -0.8187, -0.4093]}
    tolerance: {position: 0.0005, orientation_deg: 0.5}
  - position: [0.3858, -0.0655, 1.0995]  # retreat
    orientation: {quat: [0.0573, -0.3986, -0.8187, -0.4093]}
limits:
  velocity_scale: 0.5
  acceleration_scale: 0.5
timing:
  method: toppra
seed: 4

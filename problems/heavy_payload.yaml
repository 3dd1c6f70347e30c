# A 2 kg payload lifted in front of the body with the torque limits scaled to 70 %: the
# elbow needs about 12 N m just to hold the forearm level with the load (limit 14 N m), so the
# torque limits, not the velocity limits, decide how fast the lift can go.
name: heavy_payload
chain: right
payload_kg: 2.0
waypoints:
  - position: [0.40, -0.25, 1.05]
    segment: joint
  - position: [0.42, -0.28, 1.18]
limits:
  torque_scale: 0.7
timing:
  method: toppra            # time-optimal under torque limits
  grid_points: 500
controller:
  kind: computed_torque
  natural_frequency: 25
  damping_ratio: 1.0
tolerances:
  max_limit_ratio: 1.01
seed: 5

name: controller_both_forms
waypoints:
  - position: [0.40, -0.25, 1.05]
controller:
  kp: 400
  kv: 40
  natural_frequency: 20

name: sensor_noise_degrees
waypoints:
  - position: [0.40, -0.25, 1.05]
simulation:
  mismatch:
    sensor_noise_rad: 2.0

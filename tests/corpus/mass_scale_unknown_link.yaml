name: mass_scale_unknown_link
waypoints:
  - position: [0.40, -0.25, 1.05]
simulation:
  mismatch:
    mass_scale: {right_elbo_a: 1.2}

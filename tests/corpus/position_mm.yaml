name: position_mm
waypoints:
  - position: [400, -250, 1050]

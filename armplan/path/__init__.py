"""The path stage: Cartesian segments (geometry, blend), differential IK (diffik), the joint
path q(s) they produce (jointpath), and following the waypoints (follow)."""

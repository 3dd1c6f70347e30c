"""The robot model: DH description and loading (robot), kinematics, URDF, dynamics, bones."""

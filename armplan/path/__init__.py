"""The path stage: what it is given (options: Waypoint, PathOptions), Cartesian segments
(geometry, blend), differential IK (diffik), the working state over the hands (hands),
following the segments (planner), the spline and its report (assemble), the joint path q(s)
they produce (jointpath), and the entry point plan_path (follow: one hand or both, as
:class:`armplan.model.moving.MovingJoints`)."""

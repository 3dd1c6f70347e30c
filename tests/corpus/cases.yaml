# The malformed-input corpus (issue 8). Each case: the input file, the expected exit code
# (2 bad input, 1 well-formed but infeasible) and the pinned error: the whole message
# after 'armplan validate: error: ' (problem files, run in the corpus folder) or the
# InputError text of armplan.io.trajcsv.check_trajectory_csv (trajectory CSVs, joints
# right_elbow_a and right_elbow_b). Run: pytest tests/test_problem.py -k corpus
# A change of wording must be made here on purpose.
cases:
  - file: arc_end_mismatch.yaml
    kind: problem
    exit: 2
    what: "a center arc whose given end position is not where the arc ends"
    error: "arc_end_mismatch.yaml:8 waypoints[1].position: the arc ends at (0.400, -0.250, 1.150), 0.2 m from this position; give the arc's end point or leave position out"
  - file: arc_keys_on_line.yaml
    kind: problem
    exit: 2
    what: "arc keys on a line segment"
    error: "arc_keys_on_line.yaml:5 waypoints[1].center: 'center' belongs to an arc; add 'segment: arc' or remove it"
  - file: arc_missing_params.yaml
    kind: problem
    exit: 2
    what: "an arc without normal and angle_deg"
    error: "arc_missing_params.yaml:4 waypoints[1]: an arc needs 'via', or 'center' + 'normal' + 'angle_deg' (missing 'normal', 'angle_deg')"
  - file: arc_via_collinear.yaml
    kind: problem
    exit: 2
    what: "a via arc whose three points are in line"
    error: "arc_via_collinear.yaml:5 waypoints[1].via: the via point is in line with (or on) the arc's ends, so no arc passes through them; use segment: line"
  - file: bool_string.yaml
    kind: problem
    exit: 2
    what: "a string where a boolean is expected"
    error: "bool_string.yaml:5 simulation.enabled: expected true or false, got string 'yes'"
  - file: controller_both_forms.yaml
    kind: problem
    exit: 2
    what: "gains given both as kp/kv and as natural_frequency"
    error: "controller_both_forms.yaml:7 controller.natural_frequency: give either 'kp' + 'kv' or 'natural_frequency' + 'damping_ratio', not both"
  - file: dt_too_large.yaml
    kind: problem
    exit: 2
    what: "a simulation step of 1 s (out of range)"
    error: "dt_too_large.yaml:5 simulation.dt: expected a number <= 0.05 s, got 1 s"
  - file: duplicate_waypoints.yaml
    kind: problem
    exit: 2
    what: "two equal consecutive waypoints"
    error: "duplicate_waypoints.yaml:5 waypoints[2]: duplicates the previous waypoint (same position and orientation); remove it"
  - file: empty_file.yaml
    kind: problem
    exit: 2
    what: "an empty file"
    error: "empty_file.yaml:1: expected a mapping of problem keys (name, robot, chain, waypoints, ...), got null"
  - file: empty_waypoints.yaml
    kind: problem
    exit: 2
    what: "an empty waypoint list"
    error: "empty_waypoints.yaml:3 waypoints: expected at least one waypoint (the motion starts at 'start' and visits every waypoint)"
  - file: hands_and_chain.yaml
    kind: problem
    exit: 2
    what: "both chain and hands given"
    error: "hands_and_chain.yaml:3 chain: give either 'chain' or 'hands: both', not both"
  - file: hands_segment_mismatch.yaml
    kind: problem
    exit: 2
    what: "hands: both with different segment kinds at the same index"
    error: "hands_segment_mismatch.yaml:10 waypoints.left[1].segment: expected 'line' like waypoints.right[1] (the hands share one path parameter), got 'joint'"
  - file: hands_unequal.yaml
    kind: problem
    exit: 2
    what: "hands: both with lists of different lengths"
    error: "hands_unequal.yaml:7 waypoints.left: expected 2 waypoints like waypoints.right (the hands move in lockstep), got 1"
  - file: hands_with_list.yaml
    kind: problem
    exit: 2
    what: "hands: both with a single list"
    error: "hands_with_list.yaml:3 waypoints: with 'hands: both', expected a mapping {right: [...], left: [...]}, got a list"
  - file: inf_scale.yaml
    kind: problem
    exit: 2
    what: "an infinite scale factor (.inf)"
    error: "inf_scale.yaml:5 limits.velocity_scale: expected a finite number, got inf"
  - file: literal_typo.yaml
    kind: problem
    exit: 2
    what: "a misspelt timing method"
    error: "literal_typo.yaml:5 timing.method: expected one of 'toppra', 'ruckig', 'casadi', 'optimal', got string 'topra' (did you mean 'toppra'?)"
  - file: mass_scale_unknown_link.yaml
    kind: problem
    exit: 2
    what: "a mismatch on a misspelt link"
    error: "mass_scale_unknown_link.yaml:6 simulation.mismatch.mass_scale.right_elbo_a: unknown link 'right_elbo_a' (did you mean 'right_elbow_a'?)"
  - file: missing_position.yaml
    kind: problem
    exit: 2
    what: "a waypoint without position"
    error: "missing_position.yaml:4 waypoints[1].position: missing required key"
  - file: missing_waypoints.yaml
    kind: problem
    exit: 2
    what: "no waypoints key"
    error: "missing_waypoints.yaml:1 waypoints: missing required key"
  - file: name_path.yaml
    kind: problem
    exit: 2
    what: "a name that would escape the results folder"
    error: "name_path.yaml:1 name: expected a name of letters (any script), digits, '_', '-', '.' (at most 64, not starting with a symbol), got string '../../etc'"
  - file: nan_position.yaml
    kind: problem
    exit: 2
    what: "NaN in a position (.nan)"
    error: "nan_position.yaml:3 waypoints[0].position[1]: expected a finite number, got nan"
  - file: negative_override.yaml
    kind: problem
    exit: 2
    what: "a negative velocity limit override"
    error: "negative_override.yaml:7 limits.joints.right_elbow_a.velocity: expected a number > 0 rad/s, got -1 rad/s"
  - file: negative_scale.yaml
    kind: problem
    exit: 2
    what: "a negative torque scale"
    error: "negative_scale.yaml:5 limits.torque_scale: expected a number > 0, got -0.5"
  - file: not_mapping.yaml
    kind: problem
    exit: 2
    what: "a top-level list instead of a mapping"
    error: "not_mapping.yaml:1: expected a mapping of problem keys (name, robot, chain, waypoints, ...), got a list of 2"
  - file: not_utf8.yaml
    kind: problem
    exit: 2
    what: "a Latin-1 byte in the file"
    error: "not_utf8.yaml:2: not valid UTF-8 text (byte 20)"
  - file: orientation_5dof.yaml
    kind: problem
    exit: 2
    what: "an orientation target on a 5-joint chain"
    error: "orientation_5dof.yaml:5 waypoints[0].orientation: chain 'right_arm' has 5 joints: a hand orientation is reachable only on a 5-D subset of poses; use a 7-joint chain ('right' or 'left'), an axis target ('palm' or 'thumb' [dx, dy, dz]: that axis only, the rotation about it free) or drop the orientation"
  - file: orientation_both_forms.yaml
    kind: problem
    exit: 2
    what: "an orientation given as quat and rpy_deg"
    error: "orientation_both_forms.yaml:5 waypoints[0].orientation: expected exactly one of 'quat' [w, x, y, z], 'rpy_deg' [roll, pitch, yaw] or an axis target 'fingers', 'palm', 'thumb' [dx, dy, dz] (got quat, rpy_deg)"
  - file: axis_zero_direction.yaml
    kind: problem
    exit: 2
    what: "an axis target with a zero direction"
    error: "axis_zero_direction.yaml:6 waypoints[0].orientation.palm: expected a direction [dx, dy, dz], got the zero vector"
  - file: axis_two_axes.yaml
    kind: problem
    exit: 2
    what: "two axis targets at one waypoint"
    error: "axis_two_axes.yaml:5 waypoints[0].orientation: expected exactly one of 'quat' [w, x, y, z], 'rpy_deg' [roll, pitch, yaw] or an axis target 'fingers', 'palm', 'thumb' [dx, dy, dz] (got fingers, palm)"
  - file: axis_fingers_5dof.yaml
    kind: problem
    exit: 1
    what: "fingers along a direction the 5-joint arm cannot meet there"
    error: "axis_fingers_5dof.yaml:4 waypoints[0].orientation.fingers: chain 'right_arm' cannot point the fingers along [1.000, 0.000, 0.000] at this position; the nearest reachable fingers direction there is [0.969, -0.013, -0.247], 14.3 deg away; a 5-joint arm points its fingers along a direction only where the elbow, 0.446 m behind the hand, is the upper arm's 0.326 m from the shoulder: use the 7-joint chain (the waist moves the shoulder) or a 'palm' / 'thumb' target"
  - file: axis_palm_5dof_low.yaml
    kind: problem
    exit: 1
    what: "the palm down where the 5-joint arm's forearm cannot lie flat"
    error: "axis_palm_5dof_low.yaml:4 waypoints[0].orientation.palm: chain 'right_arm' cannot point the palm along [0.000, 0.000, -1.000] at this position; the nearest reachable palm direction there is [-0.246, 0.012, -0.969], 14.2 deg away; the forearm cannot lie across that direction here (use the 7-joint chain, whose waist moves the shoulder, or another position)"
  - file: axis_roll_tolerance.yaml
    kind: problem
    exit: 2
    what: "a roll tolerance on an axis target"
    error: "axis_roll_tolerance.yaml:7 waypoints[0].tolerance.roll_deg: the rotation about the palm axis is free with an axis target; roll_deg applies to a full orientation (quat or rpy_deg)"
  - file: override_deg_per_s.yaml
    kind: problem
    exit: 2
    what: "a velocity override in deg/s"
    error: "override_deg_per_s.yaml:7 limits.joints.right_elbow_a.velocity: 180 looks like deg/s; expected rad/s"
  - file: override_loosens.yaml
    kind: problem
    exit: 2
    what: "a velocity override above the robot limit"
    error: "override_loosens.yaml:7 limits.joints.right_elbow_a.velocity: 10 rad/s exceeds the robot's limit 3.5 rad/s; an override may only tighten a limit"
  - file: override_lower_degrees.yaml
    kind: problem
    exit: 2
    what: "a position limit override in degrees"
    error: "override_lower_degrees.yaml:7 limits.joints.right_elbow_b.lower: -90 looks like degrees; expected rad"
  - file: override_not_moving.yaml
    kind: problem
    exit: 2
    what: "an override on a joint that does not move"
    error: "override_not_moving.yaml:7 limits.joints.left_elbow_a: joint 'left_elbow_a' does not move in this problem; the moving joints are: waist_w1, waist_w2, right_shoulder_a, right_shoulder_b, right_elbow_a, right_elbow_b, right_wrist_a"
  - file: position_element_string.yaml
    kind: problem
    exit: 2
    what: "a string inside a position"
    error: "position_element_string.yaml:3 waypoints[0].position[1]: expected a number, got string 'a'"
  - file: position_mm.yaml
    kind: problem
    exit: 2
    what: "a position in millimetres"
    error: "position_mm.yaml:3 waypoints[0].position[0]: 400 m looks like millimetres; expected m"
  - file: position_string.yaml
    kind: problem
    exit: 2
    what: "a position written as a string"
    error: "position_string.yaml:3 waypoints[0].position: expected 3 numbers, got string '0.40, -0.25, 1.05'"
  - file: position_two_numbers.yaml
    kind: problem
    exit: 2
    what: "a position with 2 numbers"
    error: "position_two_numbers.yaml:5 waypoints[1].position: expected 3 numbers, got 2"
  - file: quat_not_unit.yaml
    kind: problem
    exit: 2
    what: "a quaternion of norm 1.41"
    error: "quat_not_unit.yaml:5 waypoints[0].orientation.quat: expected a unit quaternion [w, x, y, z], got norm 1.414"
  - file: robot_bad_dh.yaml
    kind: problem
    exit: 2
    what: "a robot file whose DH rows are inconsistent (lower limit above upper)"
    error: "bad_robot.yaml:103 segments[3].rows[2].limits: lower limit 1.74533 rad must be below upper limit -1.74533 rad (robot file named at robot_bad_dh.yaml:2 robot)"
  - file: rpy_radians.yaml
    kind: problem
    exit: 2
    what: "rpy_deg given in radians"
    error: "rpy_radians.yaml:5 waypoints[0].orientation.rpy_deg[1]: 1.5708 looks like radians (pi/2); rpy_deg is in degrees"
  - file: scale_above_one.yaml
    kind: problem
    exit: 2
    what: "a velocity scale above 1"
    error: "scale_above_one.yaml:5 limits.velocity_scale: expected a number <= 1, got 1.5"
  - file: section_not_mapping.yaml
    kind: problem
    exit: 2
    what: "a number where the limits section is expected"
    error: "section_not_mapping.yaml:4 limits: expected a mapping, got number 0.5"
  - file: seed_float.yaml
    kind: problem
    exit: 2
    what: "a non-integer seed"
    error: "seed_float.yaml:4 seed: expected an integer, got number 1.5"
  - file: sensor_noise_degrees.yaml
    kind: problem
    exit: 2
    what: "sensor noise given in degrees"
    error: "sensor_noise_degrees.yaml:6 simulation.mismatch.sensor_noise_rad: 2 looks like degrees; expected rad"
  - file: single_waypoint_at_start.yaml
    kind: problem
    exit: 2
    what: "the single waypoint is the start pose (nothing to plan)"
    error: "single_waypoint_at_start.yaml:5 waypoints[0]: is where the hand is at the start: nothing to move to; remove it or change 'start'"
  - file: start_outside_limits.yaml
    kind: problem
    exit: 2
    what: "a start angle outside the joint limits"
    error: "start_outside_limits.yaml:3 start.right_elbow_b: 30 deg is outside the joint's limits [-145, 5] deg"
  - file: start_radians.yaml
    kind: problem
    exit: 2
    what: "a start angle given in radians"
    error: "start_radians.yaml:3 start.right_elbow_b: -1.5708 looks like radians (-pi/2); start angles are in degrees"
  - file: start_unknown_joint.yaml
    kind: problem
    exit: 2
    what: "a misspelt joint in start"
    error: "start_unknown_joint.yaml:3 start.rigth_elbow_b: unknown joint 'rigth_elbow_b' (did you mean 'right_elbow_b'?); the moving joints are: waist_w1, waist_w2, right_shoulder_a, right_shoulder_b, right_elbow_a, right_elbow_b, right_wrist_a"
  - file: tolerance_mm.yaml
    kind: problem
    exit: 2
    what: "a path tolerance in millimetres"
    error: "tolerance_mm.yaml:5 path.tolerance.position: 1 m looks like millimetres; expected m"
  - file: unknown_chain.yaml
    kind: problem
    exit: 2
    what: "a misspelt chain"
    error: "unknown_chain.yaml:2 chain: unknown chain 'rigth' (did you mean 'right'?); robot 'humanoid' has: waist, right_arm, left_arm, right, left"
  - file: unknown_key_nested.yaml
    kind: problem
    exit: 2
    what: "a misspelt key inside a waypoint"
    error: "unknown_key_nested.yaml:4 waypoints[1].positon: unknown key 'positon' (did you mean 'position'?)"
  - file: unknown_key_timing.yaml
    kind: problem
    exit: 2
    what: "a misspelt key in timing"
    error: "unknown_key_timing.yaml:5 timing.metod: unknown key 'metod' (did you mean 'method'?)"
  - file: unknown_key_top.yaml
    kind: problem
    exit: 2
    what: "a misspelt top-level key"
    error: "unknown_key_top.yaml:3 waypiont: unknown key 'waypiont' (did you mean 'waypoints'?) (and 1 more error)"
  - file: unknown_robot.yaml
    kind: problem
    exit: 2
    what: "a misspelt robot name"
    error: "unknown_robot.yaml:2 robot: unknown robot 'humanoidd' (did you mean 'humanoid'?): not a bundled robot (humanoid) nor a robot file (looked for humanoidd)"
  - file: unreachable.yaml
    kind: problem
    exit: 1
    what: "a waypoint beyond any reach (well-formed, infeasible)"
    error: "unreachable.yaml:5 waypoints[1].position: the waypoint (0.400, -1.600, 1.050) m is out of reach of chain 'right' by 0.434 m: it is at least 1.217 m from the arm's root (joint right_shoulder_a) wherever the waist puts it, and the arm reaches 0.772 m"
  - file: unreachable_arc.yaml
    kind: problem
    exit: 1
    what: "an arc whose far side is beyond reach (well-formed, infeasible)"
    error: "unreachable_arc.yaml:6 waypoints[1].position: an arc point (1.400, -0.250, 1.050) m is out of reach of chain 'right_arm' by 0.680 m: it is at least 1.452 m from the arm's root (joint right_shoulder_a) at (0.000, -0.227, 1.436) m, and the arm reaches 0.772 m"
  - file: yaml_duplicate_key.yaml
    kind: problem
    exit: 2
    what: "a duplicate key"
    error: "yaml_duplicate_key.yaml:3: YAML syntax error: found duplicate key \"chain\" with value \"left\" (original value: \"right\")"
  - file: yaml_syntax.yaml
    kind: problem
    exit: 2
    what: "an unclosed flow sequence"
    error: "yaml_syntax.yaml:4: YAML syntax error: expected ',' or ']', but got ':'"
  - file: yaml_tab.yaml
    kind: problem
    exit: 2
    what: "a tab used for indentation"
    error: "yaml_tab.yaml:3: YAML syntax error: found character '\\t' that cannot start any token"
  - file: zero_scale.yaml
    kind: problem
    exit: 2
    what: "a zero acceleration scale"
    error: "zero_scale.yaml:5 limits.acceleration_scale: expected a number > 0, got 0"
  - file: missing_file.yaml
    kind: problem
    exit: 2
    what: "a file that does not exist"
    error: "missing_file.yaml: file not found"
  - file: huge.yaml
    kind: problem
    generate: huge
    exit: 2
    what: "a file over the 128 KiB limit (generated by the test)"
    error: "huge.yaml: file too large (5000066 bytes, limit 131072)"
  - file: traj_empty.csv
    kind: trajectory_csv
    exit: 2
    what: "an empty trajectory CSV"
    error: "traj_empty.csv: empty CSV: expected a header row"
  - file: traj_header_only.csv
    kind: trajectory_csv
    exit: 2
    what: "a trajectory CSV with no data rows"
    error: "traj_header_only.csv: no data rows after the header"
  - file: traj_missing_columns.csv
    kind: trajectory_csv
    exit: 2
    what: "a trajectory CSV missing qdd and tau columns"
    error: "traj_missing_columns.csv:1: missing column(s) right_elbow_a.qdd, right_elbow_a.tau, right_elbow_b.qd, right_elbow_b.qdd, right_elbow_b.tau; header has t, right_elbow_a.q, right_elbow_a.qd, right_elbow_b.q"
  - file: traj_nan.csv
    kind: trajectory_csv
    exit: 2
    what: "NaN in a trajectory CSV"
    error: "traj_nan.csv:3 right_elbow_a.q: 'nan' is not a finite number"
  - file: traj_not_number.csv
    kind: trajectory_csv
    exit: 2
    what: "a non-number in a trajectory CSV"
    error: "traj_not_number.csv:3 right_elbow_a.qd: 'abc' is not a number"
  - file: traj_ragged_row.csv
    kind: trajectory_csv
    exit: 2
    what: "a trajectory CSV row with too few fields"
    error: "traj_ragged_row.csv:3: expected 9 fields, got 7"
  - file: traj_single_row.csv
    kind: trajectory_csv
    exit: 2
    what: "a trajectory CSV with one sample"
    error: "traj_single_row.csv t: expected at least 2 samples, got 1"
  - file: traj_time_backwards.csv
    kind: trajectory_csv
    exit: 2
    what: "time going backwards"
    error: "traj_time_backwards.csv:5 t: time must strictly increase: sample 3 has t = 0.001 s after t = 0.002 s"
  - file: traj_time_repeated.csv
    kind: trajectory_csv
    exit: 2
    what: "a repeated time stamp"
    error: "traj_time_repeated.csv:4 t: time must strictly increase: sample 3 has t = 0.001 s after t = 0.001 s"
  - file: traj_utf16.csv
    kind: trajectory_csv
    exit: 2
    what: "a UTF-16 trajectory CSV"
    error: "traj_utf16.csv:1: not valid UTF-8 text (byte 0)"

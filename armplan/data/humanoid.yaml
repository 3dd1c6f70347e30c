# The humanoid of S. Parasuraman, "Kinematics and Control System Design of Manipulators
# for a Humanoid Robot": a fixed (wheeled) base, a 2-DOF waist (Table I) and two identical
# 5-DOF arms (Table II), each with a forearm + hand tool frame after joint 5.
#
# Conventions
#   * Craig's modified DH: T_i = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i) TransZ(d_i).
#     `theta_deg` of a joint row is the constant offset added to the joint value q_i.
#   * Units are SI; every angle key says its unit (`_deg`). Velocities rad/s, accelerations
#     rad/s^2, jerks rad/s^3, efforts N m, masses kg, inertias kg m^2 about the centre of mass,
#     expressed in the row's own (child link) frame.
#   * Robot base frame: x forward, y left, z up, on the floor under the waist.
#   * Lengths may name a parameter ("L_t", "-L_s") so every number has one source.
#
# Sizing: adult UK male, stature H = 1.755 m (Health Survey for England 2019, measured) and
# mass M = 85 kg (HSE 2021). Segment lengths as fractions of H (Drillis and Contini, in Winter,
# "Biomechanics and Motor Control of Human Movement"), segment masses as fractions of M,
# centres of mass and radii of gyration as fractions of segment length (Dempster, in Winter).
name: humanoid
parameters:
  H:    {value: 1.755,      source: "stature, Health Survey for England 2019 (measured mean, adult men)"}
  M:    {value: 85.0,       source: "body mass, Health Survey for England 2021"}
  L_w:  {value: 0.0,        source: "waist offset between the w1 and w2 axes; the paper leaves it unsized; 0 keeps left and right symmetric (a non-zero value is supported and tested)"}
  L_t:  {value: 0.50544,    source: "torso, waist (hip height 0.530 H) to shoulder height (0.818 H): 0.288 H, Drillis and Contini"}
  L_s:  {value: 0.2272725,  source: "half the shoulder width 0.259 H, Drillis and Contini"}
  d3:   {value: 0.32643,    source: "upper arm 0.186 H, Drillis and Contini"}
  L_f:  {value: 0.25623,    source: "forearm 0.146 H, Drillis and Contini"}
  L_h:  {value: 0.18954,    source: "hand 0.108 H, Drillis and Contini"}
  z_waist: {value: 0.93015, source: "waist joints at hip height 0.530 H above the floor (the wheeled base is fixed)"}

# Fixed transform from the robot base frame to frame 0 of the waist (Table I). Frame 0 has x
# to the left and y backwards, which puts the w2 axis (z_w2 = -y_0) pointing forward and the
# shoulder offset L_s (along x_s) across the body, as the paper's figures show.
mount: {xyz: [0.0, 0.0, z_waist], rpy_deg: [0.0, 0.0, 90.0]}

# Joint offsets (theta_deg of joint rows) make q = 0 the home pose: torso upright
# (theta_w2 = 90 deg) and arms hanging straight down (theta_2 = 90 deg). They change no row of
# Tables I and II: theta_i = q_i + offset.
segments:
  - name: waist
    parent: null
    rows:
      - name: waist_w1
        a: 0.0
        alpha_deg: 0.0
        d: 0.0
        theta_deg: 0.0
        joint: revolute
        limits: {lower_deg: -90.0, upper_deg: 90.0, velocity: 1.5, acceleration: 6.0, jerk: 60.0, effort: 120.0}
        friction: {viscous: 0.5, coulomb: 0.5}
        link: {mass: 2.0, com: [0.0, 0.0, 0.0], inertia: [0.008, 0.008, 0.008, 0.0, 0.0, 0.0],
               source: "waist housing (actuator of w2); a design value"}
      - name: waist_w2
        a: L_w
        alpha_deg: 90.0
        d: 0.0
        theta_deg: 90.0
        joint: revolute
        limits: {lower_deg: -30.0, upper_deg: 30.0, velocity: 1.5, acceleration: 6.0, jerk: 60.0, effort: 160.0}
        friction: {viscous: 0.5, coulomb: 0.5}
        link: {mass: 18.36, com: [0.25272, 0.0, 0.0], inertia: [0.26438, 0.42214, 0.42214, 0.0, 0.0, 0.0],
               source: "torso = thorax 0.216 M (Dempster); CoM at L_t/2; transverse gyration 0.3 L_t, axial 0.12 m (design values)"}
  - name: right_shoulder
    parent: waist
    rows:
      - {name: right_s, a: L_t, alpha_deg: 0.0, d: 0.0, theta_deg: 90.0, joint: fixed}
      - {name: right_a, a: L_s, alpha_deg: 0.0, d: 0.0, theta_deg: -90.0, joint: fixed}
  - name: left_shoulder
    parent: waist
    rows:
      - {name: left_s, a: L_t, alpha_deg: 0.0, d: 0.0, theta_deg: 90.0, joint: fixed}
      - {name: left_a, a: -L_s, alpha_deg: 0.0, d: 0.0, theta_deg: -90.0, joint: fixed}
  - name: right_arm
    parent: right_shoulder
    side: right
    rows: &arm_rows
      - name: shoulder_a
        a: 0.0
        alpha_deg: 0.0
        d: 0.0
        theta_deg: 0.0
        joint: revolute
        limits: {lower_deg: -170.0, upper_deg: 30.0, velocity: 3.0, acceleration: 15.0, jerk: 150.0, effort: 40.0}
        friction: {viscous: 0.1, coulomb: 0.2}
        link: {mass: 0.5, com: [0.0, 0.0, 0.0], inertia: [0.0005, 0.0005, 0.0005, 0.0, 0.0, 0.0],
               source: "shoulder housing between coincident joints 1 and 2 (keeps M(q) regular); a design value"}
      - name: shoulder_b
        a: 0.0
        alpha_deg: 90.0
        d: 0.0
        theta_deg: 90.0
        joint: revolute
        limits: {lower_deg: -180.0, upper_deg: 45.0, velocity: 3.0, acceleration: 15.0, jerk: 150.0, effort: 40.0}
        friction: {viscous: 0.1, coulomb: 0.2}
        link: {mass: 0.5, com: [0.0, 0.0, 0.0], inertia: [0.0005, 0.0005, 0.0005, 0.0, 0.0, 0.0],
               source: "shoulder housing between coincident joints 2 and 3; a design value"}
      - name: elbow_a
        a: 0.0
        alpha_deg: -90.0
        d: d3
        theta_deg: 0.0
        joint: revolute
        limits: {lower_deg: -100.0, upper_deg: 100.0, velocity: 3.5, acceleration: 20.0, jerk: 200.0, effort: 20.0}
        friction: {viscous: 0.05, coulomb: 0.1}
        link: {mass: 2.38, com: [0.0, 0.0, -0.18410652], inertia: [0.026295, 0.026295, 0.00241, 0.0, 0.0, 0.0],
               source: "upper arm 0.028 M; CoM 0.436 d3 from the shoulder; gyration 0.322 d3 (Dempster); axial as a 45 mm cylinder"}
      - name: elbow_b
        a: 0.0
        alpha_deg: 90.0
        d: 0.0
        theta_deg: 0.0
        joint: revolute
        limits: {lower_deg: -145.0, upper_deg: 5.0, velocity: 3.5, acceleration: 20.0, jerk: 200.0, effort: 20.0}
        friction: {viscous: 0.05, coulomb: 0.1}
        link: {mass: 0.3, com: [0.0, 0.0, 0.0], inertia: [0.0002, 0.0002, 0.0002, 0.0, 0.0, 0.0],
               source: "elbow housing between coincident joints 4 and 5; a design value"}
      - name: wrist_a
        a: 0.0
        alpha_deg: -90.0
        d: 0.0
        theta_deg: 0.0
        joint: revolute
        limits: {lower_deg: -120.0, upper_deg: 120.0, velocity: 4.0, acceleration: 25.0, jerk: 250.0, effort: 6.0}
        friction: {viscous: 0.02, coulomb: 0.05}
        link: {mass: 1.36, com: [0.0, 0.0, 0.1101789], inertia: [0.0081976, 0.0081976, 0.000833, 0.0, 0.0, 0.0],
               source: "forearm 0.016 M; CoM 0.430 L_f from the elbow; gyration 0.303 L_f (Dempster); axial as a 35 mm cylinder"}
    # Tool frame: the fingertips, forearm + hand length along z5 (the forearm rolls about z5).
    tool:
      name: right_hand
      xyz: [0.0, 0.0, 0.44577]
      rpy_deg: [0.0, 0.0, 0.0]
      link: {mass: 0.51, com: [0.0, 0.0, -0.09363276], inertia: [0.0016162, 0.0016162, 0.00023, 0.0, 0.0, 0.0],
             source: "hand 0.006 M; CoM 0.506 L_h from the wrist; gyration 0.297 L_h (Dempster); axial as a 30 mm cylinder"}
  - name: left_arm
    parent: left_shoulder
    side: left
    rows: *arm_rows
    # Mirror image of the right arm: joints whose axis lies in the sagittal plane at home
    # (shoulder_a, elbow_a, wrist_a) turn the other way for the same anatomical motion, so
    # their limits are negated and swapped.
    mirror_limits: [shoulder_a, elbow_a, wrist_a]
    tool:
      name: left_hand
      xyz: [0.0, 0.0, 0.44577]
      rpy_deg: [0.0, 0.0, 0.0]
      link: {mass: 0.51, com: [0.0, 0.0, -0.09363276], inertia: [0.0016162, 0.0016162, 0.00023, 0.0, 0.0, 0.0],
             source: "hand 0.006 M; CoM 0.506 L_h from the wrist; gyration 0.297 L_h (Dempster)"}

# Named chains: each a path of segments from the base. A chain that leaves a segment out sees
# it at its zero configuration.
chains:
  waist:     [waist, right_shoulder]          # Table I: base to frame a of the right shoulder
  right_arm: [right_arm]                      # Table II + tool, from the right shoulder
  left_arm:  [left_arm]
  right:     [waist, right_shoulder, right_arm]
  left:      [waist, left_shoulder, left_arm]

# Collision shapes: one or more primitives per link, in that link's frame (the URDF link of a
# DH row is its DH frame; see armplan/model/shapes.py for the kinds and their sizes). At home
# (q = 0) the torso frame waist_w2_link has x up the spine, y to the robot's right, z forward;
# the upper-arm frame (elbow_a_link) sits at the elbow with z pointing from the shoulder to
# the elbow; the forearm frame (wrist_a_link) sits at the elbow with z towards the fingertips;
# the tool frame (right_hand/left_hand) is at the fingertips with the same axes.
#
# Sizes: body breadths and depths from Pheasant and Haslegrave, "Bodyspace" (3rd ed.),
# 50th-percentile British men: chest depth 0.25 m, hip breadth 0.36 m, shoulder breadth across
# the deltoids 0.47 m, head length 0.20 m and breadth 0.16 m; lengths from the DH parameters
# above. The DH model's shoulder joints are 2 L_s = 0.4545 m apart (Drillis and Contini), a
# wider frame than Bodyspace's, so the deltoids are carried by the upper-arm capsules and the
# thorax is narrower (0.32 m) than the deltoid breadth: with the arms hanging at home every
# forearm and hand keeps more than 1 cm from the torso and the pelvis.
#
# Every shape is a capsule (and the floor a half-space): coal's capsule-capsule distance is
# closed-form (0.3 us a pair here) where a box against a capsule goes through GJK (1.4 us),
# and the thorax's rounded section is nearer the body's than a box's.
collision:
  source: "Pheasant and Haslegrave, Bodyspace, 50th-percentile British men; design values where stated"
  shapes:
    - {name: floor, link: base_link, type: halfspace, normal: [0, 0, 1], xyz: [0, 0, 0],
       source: "the floor the wheeled base stands on"}
    - {name: base, link: base_link, type: capsule, radius: 0.15, from: [0, 0, 0.15], to: [0, 0, 0.65],
       source: "wheeled base as a rounded column 0.30 m across from the floor to 0.80 m (under the pelvis); design value"}
    - {name: pelvis, link: base_link, type: capsule, radius: 0.125, from: [0, -0.035, 0.875], to: [0, 0.035, 0.875],
       source: "the waist housing on the wheeled base, across the body: 0.32 m across as the thorax, depth and height 0.25 m as the chest (design values: the robot has no thighs, and Bodyspace's hip breadth 0.36 m, measured over the buttocks, would leave the hanging forearms 12 mm from it)"}
    - {name: torso_right, link: waist_w2_link, type: capsule, radius: 0.125, from: [0.05, 0.035, 0], to: [0.43, 0.035, 0],
       source: "thorax as two upright capsules side by side: chest depth 0.25 m (Bodyspace), breadth 0.32 m (inside the shoulder joints; design value), from the waist joints to 50 mm above the shoulder joints"}
    - {name: torso_left, link: waist_w2_link, type: capsule, radius: 0.125, from: [0.05, -0.035, 0], to: [0.43, -0.035, 0],
       source: "the thorax's left half, as torso_right"}
    - {name: neck, link: waist_w2_link, type: capsule, radius: 0.06, from: [0.50, 0, 0], to: [0.64, 0, 0],
       source: "neck, 0.12 m across; design value"}
    - {name: head, link: waist_w2_link, type: capsule, radius: 0.08, from: [0.71, 0, -0.02], to: [0.71, 0, 0.02],
       source: "head length 0.20 m (front to back) and breadth 0.16 m (Bodyspace); centre 0.115 m below the stature H"}
    - {name: right_shoulder, link: right_shoulder_b_link, type: sphere, radius: 0.05, xyz: [0, 0, 0],
       source: "shoulder housing at the shoulder joints, as wide as the upper arm; a body of its own, so the upper arm is checked against the torso, neck and head"}
    - {name: right_upper_arm, link: right_elbow_a_link, type: capsule, radius: 0.05, from: [0, 0, -d3], to: [0, 0, 0],
       source: "shoulder to elbow; 0.10 m across (an upper-arm circumference of 0.31 m); design value"}
    - {name: right_forearm, link: right_wrist_a_link, type: capsule, radius: 0.035, from: [0, 0, 0], to: [0, 0, L_f],
       source: "elbow to wrist; 70 mm across; design value"}
    - {name: right_hand, link: right_hand, type: capsule, radius: 0.03, from: [0, 0, -L_h], to: [0, 0, -0.03],
       source: "wrist to the fingertips: the cap ends at the tool frame; 60 mm across, between the hand's thickness and its breadth (85 mm, Bodyspace); design value"}
    - {name: left_shoulder, link: left_shoulder_b_link, type: sphere, radius: 0.05, xyz: [0, 0, 0],
       source: "shoulder housing at the shoulder joints, as wide as the upper arm; a body of its own, so the upper arm is checked against the torso, neck and head"}
    - {name: left_upper_arm, link: left_elbow_a_link, type: capsule, radius: 0.05, from: [0, 0, -d3], to: [0, 0, 0],
       source: "as the right"}
    - {name: left_forearm, link: left_wrist_a_link, type: capsule, radius: 0.035, from: [0, 0, 0], to: [0, 0, L_f],
       source: "as the right"}
    - {name: left_hand, link: left_hand, type: capsule, radius: 0.03, from: [0, 0, -L_h], to: [0, 0, -0.03],
       source: "as the right"}
  allowed_pairs:
    generated_by: "armplan robot collision-pairs --samples 20000 --seed 0: adjacent bodies; in contact in all 20000 uniform samples of the joint limits (always); farther than 0.05 m in all of them (never)"
    pairs:
      - [floor, base, adjacent]
      - [floor, pelvis, adjacent]
      - [floor, torso_right, adjacent]
      - [floor, torso_left, adjacent]
      - [floor, neck, adjacent]
      - [floor, head, adjacent]
      - [base, pelvis, adjacent]
      - [base, torso_right, adjacent]
      - [base, torso_left, adjacent]
      - [base, neck, adjacent]
      - [base, head, adjacent]
      - [pelvis, torso_right, adjacent]
      - [pelvis, torso_left, adjacent]
      - [pelvis, neck, adjacent]
      - [pelvis, head, adjacent]
      - [torso_right, torso_left, adjacent]
      - [torso_right, neck, adjacent]
      - [torso_right, head, adjacent]
      - [torso_right, right_shoulder, adjacent]
      - [torso_right, left_shoulder, adjacent]
      - [torso_left, neck, adjacent]
      - [torso_left, head, adjacent]
      - [torso_left, right_shoulder, adjacent]
      - [torso_left, left_shoulder, adjacent]
      - [neck, head, adjacent]
      - [neck, right_shoulder, adjacent]
      - [neck, left_shoulder, adjacent]
      - [head, right_shoulder, adjacent]
      - [head, left_shoulder, adjacent]
      - [right_shoulder, right_upper_arm, adjacent]
      - [right_upper_arm, right_forearm, adjacent]
      - [right_upper_arm, right_hand, adjacent]
      - [right_forearm, right_hand, adjacent]
      - [left_shoulder, left_upper_arm, adjacent]
      - [left_upper_arm, left_forearm, adjacent]
      - [left_upper_arm, left_hand, adjacent]
      - [left_forearm, left_hand, adjacent]
      - [floor, right_shoulder, never]
      - [floor, right_upper_arm, never]
      - [floor, right_forearm, never]
      - [floor, right_hand, never]
      - [floor, left_shoulder, never]
      - [floor, left_upper_arm, never]
      - [floor, left_forearm, never]
      - [floor, left_hand, never]
      - [base, right_shoulder, never]
      - [base, right_upper_arm, never]
      - [base, left_shoulder, never]
      - [base, left_upper_arm, never]
      - [pelvis, right_shoulder, never]
      - [pelvis, right_upper_arm, never]
      - [pelvis, left_shoulder, never]
      - [pelvis, left_upper_arm, never]
      - [right_shoulder, right_forearm, never]
      - [right_shoulder, right_hand, never]
      - [right_shoulder, left_shoulder, never]
      - [left_shoulder, left_forearm, never]
      - [left_shoulder, left_hand, never]

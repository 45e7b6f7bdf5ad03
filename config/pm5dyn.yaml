# pm5dyn_ros model and node parameters: the 4-UPS-UPU machine of Chen, Feng & Zhao (2013).
#
# A standard ROS 2 parameters file: `ros2 run pm5dyn_ros dynamics_node --ros-args
# --params-file pm5dyn.yaml`. The Python library reads the same file
# (`pm5dyn_ros.core.model_from_yaml`), so node and library share one source of truth.
# The values below equal the package's embedded default (a test keeps them in sync).
# Units are SI throughout: m, rad, kg, kg*m^2, N, N*m, s. Frames: {A} base (z up),
# {B} platform; see docs/model.md. Leg 1 is the UPU leg, legs 2..5 are the UPS legs.
# Inertia tensors are [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] about the body's centre of mass in
# the body frame named in the comment (spec MECHANISM.md section 4).
dynamics_node:
  ros__parameters:
    # ---- Node: frames, names, tolerances (docs/node.md). (ro) = read-only at run time.
    base_frame: base                 # (ro) frame_id of {A}: pose, twist, accel, base wrench
    platform_frame: platform         # (ro) frame_id of {B}: platform-frame wrench
    joint_names: [leg_1, leg_2, leg_3, leg_4, leg_5]   # (ro) actuators, legs 1..5
    quaternion_tolerance: 0.001      # |norm(q) - 1| up to this is normalised, else rejected
    yaw_tolerance: 0.001             # rad: commanded yaw vs the UPU-constrained gamma
    yaw_rate_tolerance: 0.001        # rad/s: commanded yaw rate vs the constrained rate
    strict_yaw: false                # true: reject a disagreeing sample instead of warning
    wrench_timeout: 0.1              # s: an older wrench than this (by stamp) gives zero
    sync_tolerance: 0.0              # (ro) s: pose/twist/accel stamp pairing (0 = exact)
    queue_size: 10                   # (ro) samples waiting for their other parts
    publish_joint_trajectory: false  # (ro) also publish three-topic samples as a trajectory
    trajectory_time_from_start: 0.0  # s: time_from_start of that one-point trajectory
    timing_window: 1000              # (ro) samples in the compute-time p50/p99
    platform_joint: platform         # joint of desired_trajectory that is the platform
    trajectory_partial_output: false # true: publish the good points of a partly bad message
    constraint_joint: leg_1_upu_constraint  # (ro) joint name of the tau_c trajectory
    qos_depth: 10                    # (ro) messages: reliable keep-last depth of all topics
    diagnostics_period: 1.0          # (ro) s: period of /diagnostics
    # ---- Model (the machine): read by the node and by pm5dyn_ros.core.model_from_yaml.
    model:
      # Gravity in {A} (m/s^2).
      gravity: [0.0, 0.0, -9.81]
      geometry:
        # Base joint centres A_k in {A} (m), legs 1..5 as x, y, z triples:
        # A_k = 0.55 * (cos phi_k, sin phi_k, 0), phi = 0, 72, 144, -144, -72 deg (spec 2).
        base_joints: [
          0.55, 0.0, 0.0,
          0.1699593469062211, 0.5230810839623344, 0.0,
          -0.4449593469062211, 0.32328188876086034, 0.0,
          -0.4449593469062211, -0.32328188876086034, 0.0,
          0.1699593469062211, -0.5230810839623344, 0.0]
        # Platform joint centres b_k in {B} (m), legs 1..5:
        # b_k = 0.30 * (cos psi_k, sin psi_k, 0), psi = 0, 30, 110, -110, -30 deg (spec 2).
        platform_joints: [
          0.3, 0.0, 0.0,
          0.2598076211353316, 0.14999999999999997, 0.0,
          -0.10260604299770061, 0.2819077862357725, 0.0,
          -0.10260604299770061, -0.2819077862357725, 0.0,
          0.2598076211353316, -0.14999999999999997, 0.0]
        # Actuator strokes: leg length l_k = |P_k - A_k| limits (m), legs 1..5 (spec 2).
        stroke_min: [0.90, 0.90, 0.90, 0.90, 0.90]
        stroke_max: [1.40, 1.40, 1.40, 1.40, 1.40]
        # UPU leg: first (outer) axis u1 of the base U joint, unit, in {A} (spec 3).
        upu_base_axis: [1.0, 0.0, 0.0]
        # UPU leg: last (outer) axis u5 of the platform U joint, unit, in {B} (spec 3).
        upu_platform_axis: [1.0, 0.0, 0.0]
        # Home pose (X, Y, Z in m; alpha, beta in rad); the model is rejected when a leg
        # is outside its stroke here (spec 1).
        home_pose: [0.0, 0.0, 0.98, 0.0, 0.0]
        # A pose whose 5x5 actuation Jacobian has a 1-norm condition number above this is
        # reported as near-singular (dimensionless; angles in rad, lengths in m).
        max_condition_number: 1000.0
      # Moving platform, frame {B}; paper 5.1. CoM in {B} (m).
      platform:
        mass: 105.85
        inertia: [2.744, 1.920, 1.854, 0.0, 0.0, 0.0]
        com: [0.0, 0.0, 0.0]
      # UPS legs 2..5 (spec 4; paper 5.1). Body frame z along the leg axis n_k. Legs do
      # not spin about their axis, so Izz has no effect and Ixx must equal Iyy.
      ups_cylinder:
        mass: 26.0
        inertia: [1.255, 1.255, 0.033, 0.0, 0.0, 0.0]
        # CoM at A_k + com_offset * n_k (m): half the 0.76 m swing rod.
        com_offset: 0.38
      ups_piston:
        mass: 8.45
        inertia: [0.528, 0.528, 0.0016, 0.0, 0.0, 0.0]
        # CoM at P_k - com_offset * n_k (m): half the 0.88 m telescopic rod.
        com_offset: 0.44
      # UPU leg 1 bodies (spec 4). Body 1, base cross: CoM at A_1, frame x=u1, y=u2, z=u1 x u2.
      upu_base_cross:
        mass: 0.77
        inertia: [0.0038, 0.0029, 0.0011, 0.0, 0.0, 0.0]
      # Body 2, cylinder: CoM at A_1 + com_offset * s, frame x=u2 x s, y=u2, z=s.
      # Inertia assumed equal to the UPS cylinder (not in the paper's text).
      upu_cylinder:
        mass: 26.0
        inertia: [1.255, 1.255, 0.033, 0.0, 0.0, 0.0]
        com_offset: 0.38
      # Body 3, piston: CoM at P_1 - com_offset * s, frame x=u2 x s, y=u2, z=s.
      # Inertia assumed: the UPS piston scaled by mass (9.6 / 8.45).
      upu_piston:
        mass: 9.6
        inertia: [0.600, 0.600, 0.0018, 0.0, 0.0, 0.0]
        com_offset: 0.44
      # Body 4, platform cross: CoM at P_1, frame x=w, y=u2, z=w x u2.
      # Inertia assumed: body 1 scaled by mass (0.588 / 0.77).
      upu_platform_cross:
        mass: 0.588
        inertia: [0.0029, 0.0022, 0.0008, 0.0, 0.0, 0.0]
      # Body 5, flange fixed to the platform: CoM at P_1, frame {B}. Inertia assumed.
      upu_flange:
        mass: 0.28
        inertia: [0.0002, 0.0002, 0.0002, 0.0, 0.0, 0.0]
      # Optional drive terms per leg 1..5, added to the rigid-body force:
      # f_k += viscous_k * ldot_k + coulomb_k * tanh(ldot_k / coulomb_velocity)
      #        + rotor_inertia_k * (2 pi / screw_lead_k)^2 * lddot_k
      actuators:
        viscous: [0.0, 0.0, 0.0, 0.0, 0.0]          # N*s/m
        coulomb: [0.0, 0.0, 0.0, 0.0, 0.0]          # N
        coulomb_velocity: 0.001                     # m/s, smoothing of sign(ldot)
        rotor_inertia: [0.0, 0.0, 0.0, 0.0, 0.0]    # kg*m^2, motor + screw
        screw_lead: [0.01, 0.01, 0.01, 0.01, 0.01]  # m per revolution

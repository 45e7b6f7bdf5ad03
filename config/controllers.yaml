# ros2_control controllers for the 4-UPS-UPU machine, fed by pm5dyn_ros's feedforward
# (README, "Feeding a ros2_control controller"; docs/node.md). An example to adapt: the
# joint names are dynamics_node's default joint_names (leg_1..leg_5, in leg order), the gains
# are this package's default joint PD for the embedded default machine (sim/control.py:
# Kp = m w^2, Kd = 2 zeta m w with the legs' effective masses at the home pose, 20 Hz, zeta = 1).
#
# The structure is feedback PLUS feedforward. leg_trajectory_controller (a
# joint_trajectory_controller with the effort command interface) computes
#   effort = Kp (l_des - l) + Kd (ld_des - ld) + f_ff
# where l_des, ld_des and f_ff come from dynamics_node's feedforward/joint_trajectory (the
# points' positions, velocities and effort). The JTC adds a trajectory's effort as feed-forward
# from ros2_controllers 4.22.0 on (Jazzy, 2025-03, ros-controls/ros2_controllers#1200); older
# releases (4.19, for instance) refuse a trajectory with effort ("Trajectories with effort
# fields are currently not supported.") - there use pd_node, or a forward command controller
# fed by your own PD plus feedforward. Never feed feedforward/forces alone to an effort
# controller's commands: that drives the machine with no position feedback at all.
#
# dynamics_node for this controller:
#   ros2 run pm5dyn_ros dynamics_node --ros-args -p publish_joint_trajectory:=true \
#     -p trajectory_time_from_start:=0.005 \
#     -r feedforward/joint_trajectory:=/leg_trajectory_controller/joint_trajectory
# (a point that ends in the past is refused by the JTC, hence the small time_from_start lead).
controller_manager:
  ros__parameters:
    update_rate: 1000  # Hz
    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster
    leg_trajectory_controller:
      type: joint_trajectory_controller/JointTrajectoryController

leg_trajectory_controller:
  ros__parameters:
    joints: [leg_1, leg_2, leg_3, leg_4, leg_5]
    command_interfaces: [effort]
    state_interfaces: [position, velocity]
    # a stream of one-point trajectories: each replaces the last, moving through it
    allow_nonzero_velocity_at_trajectory_end: true
    gains:  # N/m, N*s/m; i = 0: the feedforward carries gravity and load, no integrator needed
      leg_1: {p: 687800.0, i: 0.0, d: 10947.0, i_clamp: 0.0, ff_velocity_scale: 0.0}
      leg_2: {p: 723000.0, i: 0.0, d: 11507.0, i_clamp: 0.0, ff_velocity_scale: 0.0}
      leg_3: {p: 584300.0, i: 0.0, d: 9299.0, i_clamp: 0.0, ff_velocity_scale: 0.0}
      leg_4: {p: 584300.0, i: 0.0, d: 9299.0, i_clamp: 0.0, ff_velocity_scale: 0.0}
      leg_5: {p: 723000.0, i: 0.0, d: 11507.0, i_clamp: 0.0, ff_velocity_scale: 0.0}
    constraints:
      goal_time: 0.0
      stopped_velocity_tolerance: 0.01

# Parameters of the robot controller's nodes (sdfc_controller). Use with
#   ros2 run sdfc_controller <node> --ros-args --params-file $(ros2 pkg prefix sdfc_controller)/share/sdfc_controller/config/controller.yaml
# Every parameter is declared with a descriptor in its node (PARAMETERS there) and validated on set.
trajectory_node:
  ros__parameters:
    use_sim_time: true
    initial_posture: home          # keyframe of sdfc_description config/postures.yaml, held until the first goal
    join_tolerance_rad: 0.005      # first /joint_states farther from initial_posture: joined a running arm, hold it
    speed_fraction: 1.0            # untimed goals: fraction of nominal_speed_deg_s (experiment 1: 0.2 .. 1.0)
    nominal_speed_deg_s: 60.0      # section 6.1
    ramp: times                    # times: accel/decel durations; limits: max_acceleration_rad_s2
    accel_time_s: 0.5              # experiment 1
    decel_time_s: 1.0              # experiment 1
    max_acceleration_rad_s2: [4.0, 4.0, 4.0, 4.0, 4.0, 4.0, 4.0]
    lockstep: false                # ticks on its clock, plans ahead (wiring shm); true: on sensor_frames(k) (wiring dds)
    publish_setpoints: false       # wiring dds: true (setpoints(k) per tick); wiring shm: the drivers sample the plan
    plan_lead_s: 0.03              # lockstep false: unstamped goals start 30 ms after the node's clock
    target_msg_type: JointState    # type of /sdfc/trajectory/target
    status_rate_hz: 10.0
    # control_msgs/action/FollowJointTrajectory and ~/controller_state (as the joint_trajectory_controller's)
    action_name: /sdfc_arm_controller/follow_joint_trajectory
    allow_partial_joints_goal: false
    action_monitor_rate_hz: 20.0   # feedback, in /joint_states stamp time (sim time)
    state_publish_rate_hz: 50.0    # ~/controller_state; 0 = off
    constraints.stopped_velocity_tolerance: 0.01   # default goal tolerances; a goal's own override them
    constraints.goal_time: 0.0     # 0: no time limit to get within the goal tolerances
    constraints.J1.trajectory: 0.0  # path tolerances [rad]; 0 = not checked
    constraints.J2.trajectory: 0.0
    constraints.J3.trajectory: 0.0
    constraints.J4.trajectory: 0.0
    constraints.J5.trajectory: 0.0
    constraints.J6.trajectory: 0.0
    constraints.J7.trajectory: 0.0
    constraints.J1.goal: 0.0       # goal tolerances [rad]; 0 = not checked
    constraints.J2.goal: 0.0
    constraints.J3.goal: 0.0
    constraints.J4.goal: 0.0
    constraints.J5.goal: 0.0
    constraints.J6.goal: 0.0
    constraints.J7.goal: 0.0
kinematics_node:
  ros__parameters:
    use_sim_time: true
    period_ticks: 20               # section 3.3: M_k, G_k every 20 ms
    urdf_path: ""                  # empty: sdfc_description's URDF
    diagnostics_every_updates: 50
joint_state_node:
  ros__parameters:
    use_sim_time: true
    publish_every_ticks: 10        # must divide kinematics_period_ticks
    kinematics_period_ticks: 20
    publish_robot_description: true
    urdf_path: ""
model_feedforward_node:
  ros__parameters:
    use_sim_time: true
    lockstep: true                 # feedforward(k) once setpoints(k) and driver_state(k-1) are in
    initial_posture: home          # homing posture: the pose of tick 0 (no driver state before it)
    queue_depth: 100
    diagnostics_period_s: 1.0
    sdfc_gains_file: ""            # friction terms from these gains; "" = the committed tuned gains
bag_recorder:
  ros__parameters:
    use_sim_time: true             # no effect on the stamps: time_source decides them
    path: ""                       # required: the bag directory to create (-p path:=DIR)
    storage: mcap                  # mcap or sqlite3
    compression: none              # none or zstd (mcap only)
    topics: [/clock, /sdfc/bus/sensor_frames, /sdfc/bus/duty, /sdfc/bus/setpoints, /sdfc/bus/dynamics,
             /sdfc/bus/driver_state, /sdfc/sim/ground_truth, /sdfc/bus/current_feedforward, /joint_states,
             /sdfc/experiment/events, /sdfc/experiment/meta, /robot_description,
             /sdfc/trajectory/joint_trajectory, /sdfc/trajectory/status]
    queue_depth: 10000             # also the most messages held until the first sim time
    flush_interval_s: 1.0
    time_source: sim               # sim: /clock and bus ticks; wall: the system clock at receipt
bag_player:
  ros__parameters:
    use_sim_time: false            # the player is the clock source (it publishes /clock)
    path: ""                       # required: the bag to play (-p path:=DIR)
    rate: 1.0                      # 0 = as fast as possible; may be changed while playing
    clock: true
    wait_for_subscribers_s: 0.0
    linger_s: 1.0
    max_gap_s: 60.0                # longer gaps of bag time are not waited for; 0 = wait for every gap

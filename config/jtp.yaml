# jtp_node parameters (Joint Trajectory Planner, docs/jtp.md).
jtp:
  ros__parameters:
    use_sim_time: true
    update_rate_hz: 50.0        # Algorithm 1 timer (node clock)
    d_min: 0.20                 # m: tool-to-target distance below which replanning stops
    waypoints: 30               # alpha, waypoints per plan (fixed on every replanning)
    replan_fraction: 0.1        # replan after this fraction of the waypoints
    max_joint_speed: 0.6        # rad/s
    slow_distance: 0.10         # m: joints slow down below this tool-to-target distance
    min_speed_scale: 0.8        # (was 0.25 m / 0.5: more blind time, target drift in dts)
    optimise_visibility: true   # eq. 22 on waypoints that lose the target
    fov_deg: 0.0                # full cone angle; 0 = the robot description's camera FOV (67 deg)
    fov_kind: vertical          # vertical | horizontal | diagonal (when fov_deg is 0)
    trigger_fraction: 1.0       # optimise when theta > trigger * FOV/2 (1: out of view only)
    close_duration: 1.0         # s for the jaw to close
    arrival_tolerance: 0.02     # rad
    arrival_timeout: 1.0        # s after the plan before closing anyway (the arm is blocked)
    stall_window: 0.2           # s: after the plan, joints that moved less than
    stall_tolerance: 0.005      # rad over this window have stopped short: close now (0: wait)
    max_pose_age: 2.0           # s
    max_pose_jump: 0.03         # m: outlier gate, G_r farther than this + speed * dt is ignored
    max_target_speed: 0.2       # m/s the gate allows the target to move
    outlier_patience: 3         # this many outliers in a row are taken as a real move (0: no gate)
    pose_timeout: 1.0           # s without a grasp pose during the approach: hold, resume on the next
    hold_min_distance: 0.30     # m: closer than this the approach goes on without fresh poses
    velocity_window: 1.5        # s of grasp poses for the target fit (0: no lead, no fit)
    min_target_speed: 0.04      # m/s: slower counts as still
    velocity_significance: 2.5  # standard errors a fitted speed must exceed to count
    smooth_target: true         # plan for the fit's position, not the newest pose's
    max_lead: 0.08              # m: most the plan leads a moving target by
    max_lead_horizon: 1.0       # s the lead looks ahead at most
    lift_height: 0.20           # m the closed gripper rises after the grasp (0: no lift)
    lift_duration: 2.0          # s
    max_attempts: 3             # grasps per target: an empty jaw retreats and tries again (1: no retry)
    empty_opening: 0.03         # m: a jaw closed further than this holds nothing
    retreat_height: 0.35        # m the open jaw rises before the next attempt
    retreat_duration: 1.5       # s
    search_timeout: 3.0         # s without a pose after a retreat: back to the start pose, then failed

# sim_bridge_node parameters (see README "Parameters").
sim_bridge:
  ros__parameters:
    use_sim_time: false        # the bridge publishes /clock; it runs on its own time
    mode: realtime             # realtime | lockstep
    scenario: static           # static | dts | dbs | dtbs | idle
    seed: 0
    physics_dt: 0.001          # s (1 kHz physics)
    control_dt: 0.005          # s (200 Hz joint states / commands)
    command_timeout: 0.05      # s of sim time; older effort commands are zeroed
    lockstep_controllers: [leg_controller, arm_controller]
    lockstep_timeout: 2.0      # wall s before the state is published again
    camera_enabled: true
    camera_rate_hz: 15.0
    camera_width: 640
    camera_height: 480
    camera_fov_deg: 67.0       # vertical FOV (MuJoCo fovy)
    shadows: false
    antialias: false
    ground_truth_rate_hz: 50.0

# Leg Joint Controller (leg_controller_node): PID + static stance feed-forward for the 12 legs.
# Gains per joint group (all four legs share them); i_clamp bounds the integral term (N*m).
# Tuned in MuJoCo (physics 1 ms, control 5 ms): test/test_controller_closed_loop.py; see
# docs/controllers.md. Other parameters keep their defaults
# (leg_joint_controller.params.LegControllerParams; docs/parameters.md lists them): this file holds
# only what differs, and the gains.
/**/leg_controller:
  ros__parameters:
    state_timeout: 0.5          # s (steady clock) without a usable /joint_states -> hold;
                                # hardware: 0.05-0.1 (docs/controllers.md)
    # A real-time loop is slower than lockstep's one period: the measured delay schedules the
    # gains down to these scales at delay_full (20 ms) and beyond (DelaySchedule; tuned with
    # 5-50 ms of jitter in test/test_controller_closed_loop.py).
    delay_gain_p: 0.3
    delay_gain_i: 0.3
    gains:
      haa: {p: 3000.0, i: 2000.0, d: 60.0, i_clamp: 100.0}
      hfe: {p: 4000.0, i: 3000.0, d: 60.0, i_clamp: 150.0}
      kfe: {p: 4000.0, i: 3000.0, d: 60.0, i_clamp: 150.0}

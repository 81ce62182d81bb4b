# Manipulator Joint Controller (arm_controller_node): PID + gravity feed-forward g(q) for the
# five arm joints, position PID with a force limit for the gripper (gripper_joint, metres).
# Tuned in MuJoCo (physics 1 ms, control 5 ms): test/test_controller_closed_loop.py; see
# docs/controllers.md. Other parameters keep their defaults
# (manipulator_joint_controller.params.ArmControllerParams; docs/parameters.md lists them):
# this file holds only what differs, and the gains.
/**/arm_controller:
  ros__parameters:
    state_timeout: 0.5          # s (steady clock) without a usable /joint_states -> hold;
                                # hardware: 0.05-0.1 (docs/controllers.md)
    # A real-time loop is slower than lockstep's one period: the measured delay schedules the
    # gains down to these scales at delay_full (20 ms) and beyond (DelaySchedule; tuned with
    # 5-50 ms of jitter in test/test_controller_closed_loop.py).
    delay_gain_p: 0.3
    delay_gain_i: 0.3
    delay_gain_d: 0.5
    gains:
      arm_joint_1: {p: 1500.0, i: 500.0, d: 80.0, i_clamp: 50.0}
      arm_joint_2: {p: 3000.0, i: 1000.0, d: 120.0, i_clamp: 100.0}
      arm_joint_3: {p: 2000.0, i: 800.0, d: 80.0, i_clamp: 80.0}
      arm_joint_4: {p: 600.0, i: 200.0, d: 15.0, i_clamp: 30.0}
      arm_joint_5: {p: 150.0, i: 50.0, d: 3.0, i_clamp: 10.0}
      gripper_joint: {p: 3000.0, i: 0.0, d: 40.0, i_clamp: 0.0}

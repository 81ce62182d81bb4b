# sim_bridge_node (the MuJoCo stand-in for the SDU-150). Every parameter and its default is
# declared from sim_bridge.bridge_config.SimBridgeConfig (docs/parameters.md lists them); this
# file holds only what differs.
/**/sim_bridge:
  ros__parameters:
    use_sim_time: false   # the bridge is the clock: it publishes /clock (sim time) in both modes

# Default parameters of sim_node: ros2 run exo_sim sim_node --ros-args --params-file <file>
# (kept equal to exo_sim/ros/sim_node.py PARAMETERS by tests/unit/test_param_files.py)
sim_node:
  ros__parameters:
    speed_mps: 1.2
    slope_deg: 0.0
    body_mass_kg: 75.35
    body_height_m: 1.745
    actuation_delay_s: 0.025
    seed: 0
    real_time_factor: 1.0
    publish_clock: auto
    policy: ''
    reset_on_fall: true
    command_watchdog_s: 0.1
    speed_regulation: true

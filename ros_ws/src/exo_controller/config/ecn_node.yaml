# Default parameters of ecn_node (ros2 run exo_controller ecn_node --ros-args --params-file ...)
ecn_node:
  ros__parameters:
    model: ecn_level
    models_dir: ""
    delay_s: 0.025
    output_delay_s: 0.0
    delay_table: ""
    condition: ""
    rate_hz: 100.0
    trigger: timer
    joint_names: [hip_flexion_l, hip_flexion_r, knee_flexion_l, knee_flexion_r]
    max_torque_nm: 50.0
    watchdog_s: 0.1
    slew_rate_nm_s: 0.0
    max_gap_s: 0.05
    commands_topic: ""
    sensor_qos: best_effort

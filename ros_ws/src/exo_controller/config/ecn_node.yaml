# Default parameters of ecn_node, generated from its parameter spec by
# `python -m exo_controller.param_files` (edit the spec, not this file).
# ros2 run exo_controller ecn_node --ros-args --params-file <this file>
ecn_node:
  ros__parameters:
    # Model folder, or a name under models_dir; 'auto' lets the terrain selector choose among
    # its models. At start a missing or bad model stops the node; while running it is refused
    # and the running model goes on. [a model folder or a name under models_dir]
    model: ecn_level
    # Folder for model names ('' = $EXO_MODELS_DIR if set, else the repository's models/). A
    # wrong folder makes every model name fail to load. (read-only while running)
    models_dir: ""
    # Terrain selector folder for model 'auto' ('' = terrain_selector under models_dir); ignored
    # otherwise. (read-only while running)
    selector: ""
    # Delay parameter fed to the network (paper default 25 ms); a value far from the delay the
    # model was trained for shifts its torque in time. [0 <= delay_s <= 1 s]
    delay_s: 0.025
    # Extra delay of the published command (delay experiments); the command stamp is shifted by
    # it. Non-zero on a device adds latency to the assistance. [0 <= output_delay_s <= 1 s]
    output_delay_s: 0.0
    # delay_table.json of exo-eval tune-delay ('' = off): at start the output delay is taken
    # from it for `condition` instead of output_delay_s. (read-only while running)
    delay_table: ""
    # Walking condition to look up in delay_table, e.g. level_1.2 or incline_5; a condition the
    # table lacks stops the node at start. (read-only while running)
    condition: ""
    # Publish rate in timer mode. The network itself always sees a 100 Hz history; a slower rate
    # publishes stale torques. [1 <= rate_hz <= 1000 Hz] (read-only while running)
    rate_hz: 100.0
    # 'timer': publish at rate_hz; 'message': once per joint_states message (no output while no
    # input arrives, besides the watchdog zero). [one of 'timer', 'message'] (read-only while
    # running)
    trigger: timer
    # Device names of hip_flexion_l, hip_flexion_r, knee_flexion_l, knee_flexion_r, in that
    # order (used on input and output). Wrong names give zero torque and a warning. [4 distinct
    # names, the device names of ['hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l',
    # 'knee_flexion_r'] in that order] (read-only while running)
    joint_names: [hip_flexion_l, hip_flexion_r, knee_flexion_l, knee_flexion_r]
    # Clamp and scale of the network's output; the models are trained for 50 N*m, another value
    # scales their torque. [0 < max_torque_nm <= 200 N*m]
    max_torque_nm: 50.0
    # The command is zero at the latest this long after the newest fresh sample (one that
    # advances the 100 Hz history), in both trigger modes; repeated or old stamps do not count.
    # Too long keeps a torque alive on a dead sensor. [0 < watchdog_s <= 10 s] (read-only while
    # running)
    watchdog_s: 0.1
    # Largest torque change rate (0 = off). Too low makes the assistance lag the gait.
    # [slew_rate_nm_s >= 0 N*m/s]
    slew_rate_nm_s: 0.0
    # Longest input gap the history bridges by interpolation; longer gaps restart it (zero
    # torque for 4 samples). [0 < max_gap_s <= 1 s] (read-only while running)
    max_gap_s: 0.05
    # Crossfade time of a model switch (a change of model, delay_s or max_torque_nm while
    # running; 0 = at once, a torque step). See core/model_switch.py for the bound it keeps. [0
    # <= switch_blend_s <= 10 s]
    switch_blend_s: 0.1
    # Float64MultiArray topic for ros2_control's forward_command_controller ('' = off), e.g.
    # exo_controller/commands. (read-only while running)
    commands_topic: ""
    # Subscription to joint_states: 'best_effort' matches any publisher but may drop samples;
    # 'reliable' matches only reliable publishers. [one of 'best_effort', 'reliable'] (read-only
    # while running)
    sensor_qos: best_effort
    # SCHED_FIFO priority (1-99) of the node's threads, so other processes on a busy CPU cannot
    # delay a control tick (0 = the normal scheduler). Needs root, CAP_SYS_NICE or an rtprio
    # limit; without them the node warns and runs normally. [0 <= realtime_priority <= 99]
    # (read-only while running)
    realtime_priority: 0

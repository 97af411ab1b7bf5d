# Default parameters of evaluator_node, generated from its parameter spec by
# `python -m exo_controller.param_files` (edit the spec, not this file).
# ros2 run exo_eval evaluator_node --ros-args --params-file <this file>
evaluator_node:
  ros__parameters:
    # Output folder for metrics.json, table1.md/.csv, report.md, figures/ (created; files of the
    # same names are replaced). Required. [an output folder] (read-only while running)
    out_dir: ""
    # Model name written into the record (the one ecn_node runs); decides model_role
    # matched/mismatch/forced. [a model name] (read-only while running)
    model_name: ecn_level
    # Torque delay the commands carry: ecn_node's output_delay_s. A wrong value shifts the
    # expected warm-up gap and the recorded delay. [0 <= delay_s <= 1 s] (read-only while
    # running)
    delay_s: 0.0
    # Bag to read subject/condition/mass from ('' = from replay/status). (read-only while
    # running)
    bag: ""
    # End the trial after this long without ground truth. [idle_timeout_s > 0 s] (read-only
    # while running)
    idle_timeout_s: 5.0
    # After replay/status says finished: end once every sample sent has its command, or after
    # this long without any message. [drain_s >= 0 s] (read-only while running)
    drain_s: 5.0
    # Also draw figures/*.png (matplotlib; adds a few seconds). (read-only while running)
    figures: true
    # Names the streams use for hip_flexion_l, hip_flexion_r, knee_flexion_l, knee_flexion_r
    # (ecn_node's joint_names). [4 distinct names for ['hip_flexion_l', 'hip_flexion_r',
    # 'knee_flexion_l', 'knee_flexion_r']] (read-only while running)
    joint_names: [hip_flexion_l, hip_flexion_r, knee_flexion_l, knee_flexion_r]

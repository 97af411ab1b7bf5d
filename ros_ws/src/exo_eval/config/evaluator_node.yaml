# Default parameters of evaluator_node: ros2 run exo_eval evaluator_node --ros-args --params-file <file>
# (kept equal to exo_eval/ros/evaluator_node.py PARAMETERS by tests/unit/test_param_files.py)
evaluator_node:
  ros__parameters:
    out_dir: ''
    model_name: ecn_level
    delay_s: 0.0
    bag: ''
    idle_timeout_s: 5.0
    drain_s: 5.0
    figures: true
    joint_names: [hip_flexion_l, hip_flexion_r, knee_flexion_l, knee_flexion_r]

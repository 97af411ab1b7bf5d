# Default parameters of recorder_node: ros2 run exo_eval recorder_node --ros-args --params-file <file>
# (kept equal to exo_eval/ros/recorder_node.py PARAMETERS by tests/unit/test_param_files.py)
recorder_node:
  ros__parameters:
    out: ''
    topics:
    - joint_states
    - biomech/joint_moments
    - exo/torque_command
    discovery_period_s: 0.1
    queue_depth: 10000
    status_period_s: 1.0
    segment_s: 0.5
    merge_on_close: true

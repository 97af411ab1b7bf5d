# Default parameters of recorder_node, generated from its parameter spec by
# `python -m exo_controller.param_files` (edit the spec, not this file).
# ros2 run exo_eval recorder_node --ros-args --params-file <this file>
recorder_node:
  ros__parameters:
    # Bag folder to create (rosbag2 version 9, MCAP). Must not exist: the node refuses to start
    # rather than overwrite. [a bag folder that does not exist] (read-only while running)
    out: ""
    # Topics to record; relative names resolve in the node namespace. A topic without a
    # publisher is subscribed when one appears. [a non-empty list of topic names] (read-only
    # while running)
    topics: [joint_states, biomech/joint_moments, exo/torque_command]
    # Graph poll period for topics not yet subscribed. Messages published before the
    # subscription exists are missed. [0 < discovery_period_s <= 10 s] (read-only while running)
    discovery_period_s: 0.1
    # Subscription queue depth; a full queue drops the oldest messages (lost, counted). [1 <=
    # queue_depth <= 100000] (read-only while running)
    queue_depth: 10000
    # Period of the JSON counts on recorder/status (0 = off). [status_period_s >= 0 s]
    # (read-only while running)
    status_period_s: 1.0
    # The open part of the bag is closed into a complete MCAP file this often: the most a killed
    # recorder loses. Larger values lose more. [0 < segment_s <= 60 s] (read-only while running)
    segment_s: 0.5
    # On a clean stop merge the segment files into one <bag>.mcap (false: keep the split bag).
    # (read-only while running)
    merge_on_close: true

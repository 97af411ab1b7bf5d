# Default parameters of replay_node, generated from its parameter spec by
# `python -m exo_controller.param_files` (edit the spec, not this file).
# ros2 run exo_eval replay_node --ros-args --params-file <this file>
replay_node:
  ros__parameters:
    # Trial bag folder (exo_eval layout). Missing or unreadable: the node exits 2 naming the
    # file. [a bag folder] (read-only while running)
    bag: ""
    # Real-time factor (1.0 = recorded timing, 20.0 = 20x faster). Stamps are the bag's own at
    # any rate; too fast for the controller queues the samples up (reliable) or drops them (best
    # effort). [0.01 <= rate <= 1000] (read-only while running)
    rate: 1.0
    # Start again at the end; stamps of later passes continue after the last one (never
    # backwards). (read-only while running)
    loop: false
    # Bag time skipped at the start. [start_offset_s >= 0 s] (read-only while running)
    start_offset_s: 0.0
    # Publish /clock with the stamp of the last sample sent, so use_sim_time nodes follow the
    # bag. (read-only while running)
    publish_clock: false
    # Start only when joint_states has at least this many subscriptions (0 = at once). Samples
    # sent before a subscriber matched are lost to it. [0 <= wait_for_subscribers <= 1000]
    # (read-only while running)
    wait_for_subscribers: 0
    # Same for biomech/joint_moments. [0 <= wait_for_moment_subscribers <= 1000] (read-only
    # while running)
    wait_for_moment_subscribers: 0
    # Wall time between the subscriptions being there and the first sample (lets subscribers
    # finish their side of discovery; too short loses the first samples). [0 <= start_delay_s <=
    # 60 s] (read-only while running)
    start_delay_s: 0.5
    # Exit 0 at the end of the bag (not looping) once reliable subscribers acknowledged
    # everything; false keeps the node alive. (read-only while running)
    exit_at_end: true

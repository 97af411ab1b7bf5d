# Default parameters of sim_node, generated from its parameter spec by
# `python -m exo_controller.param_files` (edit the spec, not this file).
# ros2 run exo_sim sim_node --ros-args --params-file <this file>
sim_node:
  ros__parameters:
    # Commanded walking speed; the policy is trained on 0.65-2.0 m/s, outside it the human may
    # fall. [0.3 <= speed_mps <= 3 m/s] (read-only while running)
    speed_mps: 1.2
    # Ground slope, incline positive. [-15 <= slope_deg <= 15 deg] (read-only while running)
    slope_deg: 0.0
    # Body mass (default: the median adult of the anthropometric table); scales segment masses.
    # [53.6 <= body_mass_kg <= 97.1 kg] (read-only while running)
    body_mass_kg: 75.35
    # Body height (default: the median adult); scales segment lengths. [1.55 <= body_height_m <=
    # 1.94 m] (read-only while running)
    body_height_m: 1.745
    # Delay from torque command to applied exo torque, rounded up to 2 ms physics steps. [0 <=
    # actuation_delay_s <= 1 s] (read-only while running)
    actuation_delay_s: 0.025
    # Simulation seed. [0 <= seed <= 2147483647] (read-only while running)
    seed: 0
    # Simulated seconds per wall second. != 1 should be used with publish_clock and use_sim_time
    # in the other nodes, else their clocks disagree with the stamps. [0.01 <= real_time_factor
    # <= 100] (read-only while running)
    real_time_factor: 1.0
    # 'auto' (publish /clock when real_time_factor != 1), 'true' or 'false'. [one of 'auto',
    # 'true', 'false'] (read-only while running)
    publish_clock: auto
    # Human policy folder ('' = models/human_policy, for human 'myoleg'
    # models/human_policy_myoleg; 'none' = reference PD only, or the MyoLeg controller alone;
    # falls in about 1 s). (read-only while running)
    policy: ""
    # Start again at the reference pose after a fall (else stop stepping). (read-only while
    # running)
    reset_on_fall: true
    # A torque command older than this (sim time) is dropped; too long keeps applying a dead
    # controller's torque. [0 < command_watchdog_s <= 10 s] (read-only while running)
    command_watchdog_s: 0.1
    # Outer PI speed loop: the policy's speed input is adjusted so that the mean speed follows
    # speed_mps (false = unchanged). (read-only while running)
    speed_regulation: true
    # Human model: 'planar' (torque-driven, the trained policy) or 'myoleg' (myo-sim 80-muscle
    # legs: the trained MyoLeg policy on a reference-tracking controller, MCN; falls within
    # about 2 s). [one of 'planar', 'myoleg'] (read-only while running)
    human: planar
    # MyoLeg MCN folder for human 'myoleg' ('' = models/mcn_myoleg). (read-only while running)
    mcn: ""

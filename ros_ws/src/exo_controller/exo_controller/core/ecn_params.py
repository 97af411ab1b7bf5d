"""The parameters of ecn_node, each stated once (pure; see :mod:`exo_controller.core.param_spec`).

:class:`~exo_controller.core.controller.ControllerConfig` and
:class:`~exo_controller.core.node_config.EcnNodeConfig` take their defaults and ranges from
:data:`ECN_NODE_SPEC`; ``config/ecn_node.yaml`` and docs/parameters.md are rendered from it.
"""

from __future__ import annotations

from exo_controller.core.features import DEFAULT_DELAY_S, JOINT_NAMES, MAX_TORQUE_NM
from exo_controller.core.param_spec import NodeSpec, ParamSpec

#: ``model`` value that lets the terrain selector choose the model.
AUTO_MODEL = 'auto'


def _device_names(value: object) -> bool:
    names = tuple(value)
    return len(names) == len(JOINT_NAMES) and len(set(names)) == len(names) and all(names)


ECN_NODE_SPEC = NodeSpec('ecn_node', 'exo_controller', (
    ParamSpec('model', 'ecn_level',
              "Model folder, or a name under models_dir; 'auto' lets the terrain selector "
              'choose among its models. At start a missing or bad model stops the node; while '
              'running it is refused and the running model goes on.',
              runtime=True, check=bool, requirement='a model folder or a name under models_dir'),
    ParamSpec('models_dir', '',
              "Folder for model names ('' = $EXO_MODELS_DIR if set, else the repository's "
              'models/). A wrong folder makes every model name fail to load.'),
    ParamSpec('selector', '',
              "Terrain selector folder for model 'auto' ('' = terrain_selector under "
              'models_dir); ignored otherwise.'),
    ParamSpec('delay_s', DEFAULT_DELAY_S,
              'Delay parameter fed to the network (paper default 25 ms); a value far from '
              'the delay the model was trained for shifts its torque in time.',
              unit='s', low=0.0, high=1.0, runtime=True),
    ParamSpec('output_delay_s', 0.0,
              'Extra delay of the published command (delay experiments); the command stamp is '
              'shifted by it. Non-zero on a device adds latency to the assistance.',
              unit='s', low=0.0, high=1.0, runtime=True),
    ParamSpec('delay_table', '',
              "delay_table.json of exo-eval tune-delay ('' = off): at start the output delay "
              'is taken from it for `condition` instead of output_delay_s.'),
    ParamSpec('condition', '',
              'Walking condition to look up in delay_table, e.g. level_1.2 or incline_5; a '
              'condition the table lacks stops the node at start.'),
    ParamSpec('rate_hz', 100.0,
              'Publish rate in timer mode. The network itself always sees a 100 Hz history; '
              'a slower rate publishes stale torques.',
              unit='Hz', low=1.0, high=1000.0),
    ParamSpec('trigger', 'timer',
              "'timer': publish at rate_hz; 'message': once per joint_states message (no "
              'output while no input arrives, besides the watchdog zero).',
              choices=('timer', 'message')),
    ParamSpec('joint_names', JOINT_NAMES,
              'Device names of hip_flexion_l, hip_flexion_r, knee_flexion_l, knee_flexion_r, '
              'in that order (used on input and output). Wrong names give zero torque and a '
              'warning.',
              check=_device_names,
              requirement=f'{len(JOINT_NAMES)} distinct names, the device names of '
                          f'{list(JOINT_NAMES)} in that order'),
    ParamSpec('max_torque_nm', MAX_TORQUE_NM,
              "Clamp and scale of the network's output; the models are trained for 50 N*m, "
              'another value scales their torque.',
              unit='N*m', low=0.0, high=200.0, low_open=True, runtime=True),
    ParamSpec('watchdog_s', 0.1,
              'The command is zero at the latest this long after the newest fresh sample (one '
              'that advances the 100 Hz history), in both trigger modes; repeated or old stamps '
              'do not count. Too long keeps a torque alive on a dead sensor.',
              unit='s', low=0.0, high=10.0, low_open=True),
    ParamSpec('slew_rate_nm_s', 0.0,
              'Largest torque change rate (0 = off). Too low makes the assistance lag the '
              'gait.',
              unit='N*m/s', low=0.0, runtime=True),
    ParamSpec('max_gap_s', 0.05,
              'Longest input gap the history bridges by interpolation; longer gaps restart it '
              '(zero torque for 4 samples).',
              unit='s', low=0.0, high=1.0, low_open=True),
    ParamSpec('switch_blend_s', 0.1,
              'Crossfade time of a model switch (a change of model, delay_s or max_torque_nm '
              'while running; 0 = at once, a torque step). See core/model_switch.py for the '
              'bound it keeps.',
              unit='s', low=0.0, high=10.0, runtime=True),
    ParamSpec('commands_topic', '',
              "Float64MultiArray topic for ros2_control's forward_command_controller ('' = off),"
              ' e.g. exo_controller/commands.'),
    ParamSpec('sensor_qos', 'best_effort',
              "Subscription to joint_states: 'best_effort' matches any publisher but may drop "
              "samples; 'reliable' matches only reliable publishers.",
              choices=('best_effort', 'reliable')),
    ParamSpec('realtime_priority', 0,
              "SCHED_FIFO priority (1-99) of the node's threads, so other processes on a busy "
              'CPU cannot delay a control tick (0 = the normal scheduler). Needs root, '
              'CAP_SYS_NICE or an rtprio limit; without them the node warns and runs normally.',
              low=0, high=99),
))

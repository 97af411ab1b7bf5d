"""docs/foxglove_layout.json: every panel shows a field the recorded topics really have."""

from __future__ import annotations

import json
from pathlib import Path
import re

from rosbags.typesys import get_typestore, Stores

from exo_controller.core.features import JOINT_NAMES
from exo_eval.pipeline import STATUS_TOPICS, TOPICS

LAYOUT = Path(__file__).resolve().parents[2] / 'docs' / 'foxglove_layout.json'
TYPES = {'/joint_states': 'sensor_msgs/msg/JointState',
         '/biomech/joint_moments': 'sensor_msgs/msg/JointState',
         '/exo/torque_command': 'sensor_msgs/msg/JointState',
         '/replay/status': 'std_msgs/msg/String', '/recorder/status': 'std_msgs/msg/String'}
PATH = re.compile(r'^(?P<topic>/[\w/]+)\.(?P<field>\w+)(\[(?P<index>\d+)\])?$')


def panel_ids(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return panel_ids(node['first']) + panel_ids(node['second'])


def test_layout_panels_name_recorded_topics_and_fields():
    layout = json.loads(LAYOUT.read_text())
    assert sorted(panel_ids(layout['layout'])) == sorted(layout['configById'])
    assert set(TYPES) == {'/' + t for t in TOPICS + STATUS_TOPICS}
    fields = get_typestore(Stores.ROS2_JAZZY).fielddefs
    paths = []
    for panel_id, config in layout['configById'].items():
        if panel_id.startswith('Plot!'):
            paths += [(p['value'], p.get('label', '')) for p in config['paths']]
        else:
            paths.append((config['topicPath'], ''))
    assert len(paths) == 4 + 4 + 4 + 2
    for value, label in paths:
        match = PATH.match(value)
        assert match, value
        names = [f[0] for f in fields[TYPES[match['topic']]][1]]
        assert match['field'] in names, value
        if match['index'] is not None:  # the messages list joints in JOINT_NAMES order
            assert JOINT_NAMES[int(match['index'])] in label, (value, label)

"""``exo-eval evaluate`` imports only what a run needs.

A fresh interpreter (so earlier tests' imports do not count) builds the command's parser,
imports the modules its run uses and reads a plain trial bag: rosbags (whose type store alone
is a noticeable share of a short command's start-up) and matplotlib (figures are optional)
stay unimported, and :mod:`exo_eval.core.normative` does not pull scipy.interpolate in until a
spline is fitted.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SAMPLE_BAG = Path(__file__).resolve().parents[2] / 'data' / 'samples' / 'SCHWARTZ_level_1.2'

PROBE = """
import json, sys
import exo_eval.cli as cli
cli.build_parser()
from exo_eval.core.bags import find_bags, read_trial
from exo_eval.core.document import build_metrics_document
from exo_eval.core.evaluate import evaluate_trials
from exo_eval.core.report import write_outputs
trial = read_trial(find_bags(sys.argv[1])[0])
print(json.dumps({'n': len(trial.time_s), 'loaded': sorted(
    m for m in sys.modules if m.split('.')[0] in ('rosbags', 'matplotlib'))}))
"""


def _run(code: str, *args: str) -> dict:
    out = subprocess.run([sys.executable, '-c', code, *args], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_evaluate_run_imports_neither_rosbags_nor_matplotlib() -> None:
    found = _run(PROBE, str(SAMPLE_BAG))
    assert found['n'] > 0
    assert found['loaded'] == []


def test_normative_imports_scipy_interpolate_on_first_spline() -> None:
    code = """
import json, sys
import numpy as np
from exo_eval.core import normative
before = 'scipy.interpolate' in sys.modules
spline = normative.periodic_spline(np.linspace(0, 1, 5), np.array([0., 1., 0., -1., 0.]))
print(json.dumps({'before': before, 'after': 'scipy.interpolate' in sys.modules,
                  'value': float(spline(0.25))}))
"""
    found = _run(code)
    assert found == {'before': False, 'after': True, 'value': 1.0}

"""``exo-eval evaluate`` imports only what a run needs.

A fresh interpreter (so earlier tests' imports do not count) builds the command's parser,
imports the modules its run uses and reads a plain trial bag: rosbags (whose type store alone
is a noticeable share of a short command's start-up) and matplotlib (figures are optional)
stay unimported, and :mod:`exo_eval.core.normative` does not pull scipy.interpolate in until a
spline is fitted. The whole command, run on two sample bags with the shipped models, the
mismatch pairs and the baselines, imports neither torch (models load as numpy arrays and the
network runs in numpy) nor scipy.signal (gait's peak finding is numpy), and runs OpenBLAS on
one thread.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SAMPLE_BAG = REPO / 'data' / 'samples' / 'SCHWARTZ_level_1.2'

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


def test_evaluate_command_imports_neither_torch_nor_scipy_signal(tmp_path: Path) -> None:
    bags = tmp_path / 'bags'
    bags.mkdir()
    for name in ('SCHWARTZ_level_0.9', 'SCHWARTZ_level_1.2'):
        shutil.copytree(REPO / 'data' / 'samples' / name, bags / name)
    code = """
import json, os, sys
from exo_eval import cli
rc = cli.main(sys.argv[1:])
print(json.dumps({'rc': rc, 'blas_threads': os.environ.get('OPENBLAS_NUM_THREADS'),
                  'loaded': sorted(m for m in sys.modules
                                   if m.split('.')[0] == 'torch' or m == 'scipy.signal')}))
"""
    out = tmp_path / 'out'
    env = {k: v for k, v in os.environ.items() if k != 'OPENBLAS_NUM_THREADS'}
    proc = subprocess.run([sys.executable, '-c', code, 'evaluate', '--bags', str(bags),
                           '--models', str(REPO / 'models'), '--mismatch', '--baselines',
                           '--no-figures', '--quiet', '--out', str(out)],
                          capture_output=True, text=True, check=True, env=env)
    found = json.loads(proc.stdout.strip().splitlines()[-1])
    assert found == {'rc': 0, 'blas_threads': '1', 'loaded': []}
    document = json.loads((out / 'metrics.json').read_text())
    assert len(document['trials']) > 0

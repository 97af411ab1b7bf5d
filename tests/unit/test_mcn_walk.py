"""Closed-loop muscle walk: HCN -> PD torque -> MCN -> MuJoCo muscles (``exo-sim mcn-walk``)."""

import argparse
import csv
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from exo_sim import cli_mcn
from exo_sim.core.mcn.network import load_mcn
from exo_sim.core.mcn.walk import MuscleHumanSim
from exo_sim.core.sim.model_builder import EXO_JOINTS, LEG_JOINTS
from exo_sim.core.sim.muscles import MUSCLE_NAMES, MuscleOptions
from exo_sim.core.sim.simulator import SimConfig

REPO = Path(__file__).resolve().parents[2]
MCN_DIR = REPO / 'models' / 'mcn'
POLICY_DIR = REPO / 'models' / 'human_policy'
EXO_IN_LEG = [LEG_JOINTS.index(j) for j in EXO_JOINTS]


def _run(argv):
    parser = argparse.ArgumentParser(prog='exo-sim')
    cli_mcn.add_parser(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.fixture(scope='module')
def mcn():
    return load_mcn(MCN_DIR)


def _sim(mcn, dynamics, **kw):
    cfg = SimConfig(physics_dt_s=0.002, control_dt_s=0.002, **kw)
    sim = MuscleHumanSim(cfg, mcn, MuscleOptions(activation_dynamics=dynamics))
    q = np.array([0.3, -0.1, 0.4, 0.1, 0.05, -0.1])
    sim.reset_to(q, np.array([1.0, -1.0, -2.0, 1.5, 0.5, -0.5]), speed_mps=1.2)
    return sim


@pytest.mark.parametrize('dynamics', [False, True])
def test_reported_muscle_torque_is_the_affine_map_of_the_activations(mcn, dynamics):
    """bio_nm = qfrc_actuator - exo equals L a + b of muscles.py at the pre-step state."""
    sim = _sim(mcn, dynamics, actuation_delay_s=0.0)
    target = sim.joint_angles() + np.array([0.2, -0.3, 0.1, -0.2, 0.1, 0.05])
    exo = np.array([10.0, -20.0, 5.0, -8.0])
    for _ in range(3):   # let the exo command through the (zero) delay line, move a bit
        sim.step(target, exo)
    qpos, qvel = sim.data.qpos.copy(), sim.data.qvel.copy()
    act_before = sim.data.act[sim.muscles.act_adr].copy() if dynamics else None
    info = sim.step(target, exo)
    big_l, b = sim.muscles.affine_map(qpos, qvel, mujoco.MjData(sim.model))
    a = act_before if dynamics else sim.data.ctrl[sim.muscles.muscle_ids]
    assert np.allclose(info.bio_nm, big_l @ a + b, rtol=1e-9, atol=1e-7)
    assert np.allclose(info.exo_nm, exo)
    assert np.allclose(info.total_nm[EXO_IN_LEG], info.bio_nm[EXO_IN_LEG] + exo)
    # The desired torque given to the MCN is the PD torque minus the exo torque.
    pd = sim.kp * (target - qpos[sim._qadr]) - sim.kd * qvel[sim._dadr]
    pd[EXO_IN_LEG] -= exo
    assert np.allclose(info.desired_nm, np.clip(pd, -sim._limit, sim._limit))
    assert np.allclose(info.error_sq_nm2, (info.bio_nm - info.desired_nm) ** 2)


def test_activation_compensation_reaches_the_target_in_one_step(mcn):
    sim = _sim(mcn, True)
    adr = sim.muscles.act_adr
    act = np.linspace(0.05, 0.6, len(MUSCLE_NAMES))
    target = act + np.where(np.arange(len(act)) % 2 == 0, 0.05, -0.002)  # reachable changes
    ctrl = sim._compensated(act, target)
    assert np.all((ctrl >= 0) & (ctrl <= 1))
    d = sim.data
    d.act[adr] = act
    d.ctrl[sim.muscles.muscle_ids] = ctrl
    mujoco.mj_step(sim.model, d)
    assert np.allclose(d.act[adr], target, atol=1e-9)


def test_mcn_walk_two_seconds_without_activation_dynamics(tmp_path):
    out = tmp_path / 'walk'
    assert _run(['mcn-walk', '--speed', '1.2', '--duration', '2', '--no-activation-dynamics',
                 '--mcn', str(MCN_DIR), '--policy', str(POLICY_DIR), '--out', str(out)]) == 0
    s = json.loads((out / 'summary.json').read_text())
    assert s['fell'] is False and s['time_walked_s'] == pytest.approx(2.0)
    assert 0.9 < s['mean_speed_mps'] < 1.5
    for k in ('hip_l', 'hip_r', 'knee_l', 'knee_r'):
        m = s['moments'][k]
        assert 10.0 < m['bio_rms_nm'] < m['bio_peak_nm'] and m['exo_rms_nm'] == 0.0
    mu = s['muscle']
    assert set(mu['tracking_rms_nm']) == set(LEG_JOINTS)
    # Measured (2 s from the start, 2 ms step): hips/knees 0.6-1.4 N*m, ankles 22-33 N*m
    # (the ankle asks for more than the muscles give at the start and around push-off).
    for j in LEG_JOINTS[:4]:
        assert 0.0 < mu['tracking_rms_nm'][j] < 4.0, (j, mu['tracking_rms_nm'])
    for j in LEG_JOINTS[4:]:
        assert np.isfinite(mu['tracking_rms_nm'][j]) and mu['tracking_rms_nm'][j] < 60.0
    assert set(mu['mean_activation']) == set(MUSCLE_NAMES)
    assert 0.02 < mu['mean_activation_all'] < 0.5
    assert s['real_time_factor'] > 0 and s['activation_dynamics'] is False
    with open(out / 'timeseries.csv') as f:
        rows = list(csv.reader(f))
    assert len(rows) == 201 and len(rows[0]) == 1 + 6 * 4 + 4 + 2 + 18
    assert rows[0][-1] == MUSCLE_NAMES[-1] + '_activation'


def test_bad_mcn_folder_exits_2_naming_the_file(tmp_path, capsys):
    bad = tmp_path / 'mcn'
    bad.mkdir()
    (bad / 'model_card.json').write_text('{"format_version": 1}')
    assert _run(['mcn-walk', '--speed', '1.2', '--duration', '1', '--mcn', str(bad),
                 '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert 'weights.safetensors' in err and str(bad) in err
    assert not (tmp_path / 'o').exists()
    assert _run(['mcn-walk', '--speed', '1.2', '--fmax-scale', '0', '--mcn', str(MCN_DIR),
                 '--out', str(tmp_path / 'o')]) == 2
    assert 'fmax_scale' in capsys.readouterr().err


def test_mcn_walk_with_an_ecn_applies_exo_torque(tmp_path):
    from exo_controller.core.model_io import save_model
    from exo_controller.core.ecn_torch import make_network
    ecn = save_model(tmp_path / 'ecn_test', make_network(2), name='ecn_test', terrain='level',
                     training={'note': 'test network, untrained'})
    out = tmp_path / 'walk'
    assert _run(['mcn-walk', '--speed', '1.2', '--duration', '1', '--no-activation-dynamics',
                 '--ecn', str(ecn), '--mcn', str(MCN_DIR), '--policy', str(POLICY_DIR),
                 '--out', str(out)]) == 0
    s = json.loads((out / 'summary.json').read_text())
    assert s['ecn']['name'] == 'ecn_test'
    joints = ('hip_l', 'hip_r', 'knee_l', 'knee_r')
    assert all(s['moments'][k]['exo_rms_nm'] > 0.0 for k in joints)
    assert s['time_walked_s'] > 0.5
    assert all(np.isfinite(v) for v in s['muscle']['tracking_rms_nm'].values())

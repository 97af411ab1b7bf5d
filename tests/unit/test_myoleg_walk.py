"""``exo-sim walk --human myoleg``: a short smoke walk, its summary fields, the planar default."""

import argparse
import csv
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('myo_sim')

from exo_sim import cli_walk  # noqa: E402
from exo_sim.core.walk.runner import WalkConfig  # noqa: E402
from exo_sim.core.walk.walk import run_walk  # noqa: E402

MCN = Path(__file__).resolve().parents[2] / 'models' / 'mcn_myoleg'


def _run(argv):
    parser = argparse.ArgumentParser(prog='exo-sim')
    cli_walk.add_parser(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.mark.skipif(not (MCN / 'model_card.json').is_file(), reason='no MyoLeg MCN')
def test_myoleg_walk_smoke_writes_the_muscle_fields(tmp_path):
    out = tmp_path / 'walk'
    assert _run(['walk', '--human', 'myoleg', '--speed', '1.2', '--duration', '0.3',
                 '--out', str(out)]) == 0
    s = json.loads((out / 'summary.json').read_text())
    assert s['human_model'] == 'myoleg' and s['muscle_count'] == 80
    assert 0.0 < s['effort']['activation_sq_mean'] < 80.0
    assert s['time_walked_s'] == pytest.approx(0.3) and not s['fell']
    for key in ('mean_speed_mps', 'moments', 'real_time_factor', 'commanded_speed_mps'):
        assert key in s
    assert set(s['muscle']['tracking_rms_nm']) == {
        'hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l', 'knee_flexion_r', 'ankle_dorsi_l',
        'ankle_dorsi_r'}
    assert s['moments']['knee_r']['bio_rms_nm'] > 1.0  # the muscles carry the body
    with open(out / 'timeseries.csv') as f:
        rows = list(csv.reader(f))
    assert len(rows) == 31 and rows[0][0] == 'time_s'
    # the pelvis moves forward at about the commanded speed in the first 0.3 s
    assert 0.8 < s['mean_speed_mps'] < 1.6


def test_myoleg_walk_without_an_mcn_folder_is_a_clear_error(tmp_path, capsys):
    assert _run(['walk', '--human', 'myoleg', '--speed', '1.2', '--duration', '0.1',
                 '--mcn', str(tmp_path / 'none'), '--out', str(tmp_path / 'o')]) == 2
    assert 'MyoLeg MCN folder' in capsys.readouterr().err


def test_planar_walk_reports_the_planar_human():
    s = run_walk(WalkConfig(), 0.05, policy=None).summary
    assert s['human_model'] == 'planar' and s['muscle_count'] == 0
    assert s['effort'] == {'activation_sq_mean': None}
    assert np.isfinite(s['time_walked_s'])


def _gl_or_skip():
    from exo_sim.core.sim.myoleg_render import check_gl, RenderError
    try:
        check_gl()
    except RenderError as err:
        pytest.skip(f'no offscreen GL here: {err}')


@pytest.mark.skipif(not (MCN / 'model_card.json').is_file(), reason='no MyoLeg MCN')
def test_video_gif_and_snapshots_are_written(tmp_path):
    _gl_or_skip()
    from PIL import Image
    video = tmp_path / 'walk.gif'
    assert _run(['walk', '--human', 'myoleg', '--speed', '1.2', '--duration', '0.1',
                 '--video', str(video), '--out', str(tmp_path / 'o')]) == 0
    with Image.open(video) as gif:
        assert gif.n_frames >= 2 and gif.size == (320, 320)
    with Image.open(tmp_path / 'walk_snapshots.png') as strip:
        assert strip.size[1] == 320 and strip.size[0] >= 640
        assert np.asarray(strip).std() > 5.0  # a picture, not a blank frame


@pytest.mark.skipif(not (MCN / 'model_card.json').is_file(), reason='no MyoLeg MCN')
def test_video_mp4_is_h264_with_one_frame_per_four_control_steps(tmp_path):
    _gl_or_skip()
    imageio = pytest.importorskip('imageio.v2')
    video = tmp_path / 'walk.mp4'
    assert _run(['walk', '--human', 'myoleg', '--speed', '1.2', '--duration', '0.4',
                 '--video', str(video), '--out', str(tmp_path / 'o')]) == 0
    reader = imageio.get_reader(video, format='FFMPEG')
    try:
        meta = reader.get_meta_data()
        frames = [f for f in reader]
    finally:
        reader.close()
    assert meta['codec'] == 'h264' and meta['fps'] == pytest.approx(25.0)
    assert len(frames) == 10 and frames[0].shape == (320, 320, 3)
    assert np.std(frames[-1]) > 5.0  # a picture, not a blank frame
    assert (tmp_path / 'walk_snapshots.png').is_file()


def test_snapshots_span_one_stride(tmp_path):
    from PIL import Image
    from exo_sim.core.sim.myoleg_render import save_strip
    frames = [np.full((4, 6, 3), i, np.uint8) for i in range(40)]
    save_strip(frames[:29], tmp_path / 's.png')
    strip = np.asarray(Image.open(tmp_path / 's.png'))
    # 8 frames evenly over the first stride's 29: the first and the last of them
    assert strip.shape == (4, 48, 3) and strip[0, 0, 0] == 0 and strip[0, -1, 0] == 28


def test_an_unknown_video_type_is_refused_before_walking(tmp_path, capsys):
    assert _run(['walk', '--human', 'myoleg', '--speed', '1.2', '--duration', '0.1',
                 '--video', str(tmp_path / 'walk.avi'), '--out', str(tmp_path / 'o')]) == 2
    assert '.mp4, .gif' in capsys.readouterr().err
    assert not (tmp_path / 'o').exists()


def test_an_unknown_gl_platform_is_a_clear_error(monkeypatch):
    from exo_sim.core.sim.myoleg_render import check_gl, RenderError
    monkeypatch.setenv('MUJOCO_GL', 'osmesa')
    try:
        import mujoco.osmesa  # noqa: F401
        from mujoco.osmesa import GLContext
        GLContext(8, 8).free()
    except Exception:
        with pytest.raises(RenderError, match='MUJOCO_GL=osmesa'):
            check_gl()
    else:
        pytest.skip('OSMesa works here')

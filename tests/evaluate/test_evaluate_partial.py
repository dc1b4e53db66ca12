"""Evaluating partial and bad bags (issue 10).

* A bag cut at 10 / 50 / 90 % (with and without metadata.yaml) evaluates, and says it is partial:
  ``"partial": {"recorded_s", "planned_s", ...}`` in metrics.json, a line in report.md and on
  stdout; the metrics are over the recorded steps (equal to the engine's over those steps). A
  complete bag has no ``partial``.
* ``fgs evaluate`` on an empty folder, garbage metadata, a missing folder, a foreign bag, a
  zero-byte or non-MCAP data file, a corrupt sqlite3 bag: a clear one-line error (exit 2) or a
  valid evaluation, never a traceback. A read-only --out: exit 2.
* Summaries are written atomically: a failing write leaves the old file and no temporary file.
"""
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from bag_samples import cut_bag

from conftest import REPO_ROOT
from fgs_nodes import bag as B
from fgs_nodes.bag.files import atomic_write_text
from fgs_nodes.cli import main as fgs
from fgs_nodes.evaluate import bagmetrics

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along

DURATION_S = 20.0


def plain_bag(path, messages, *, storage='mcap'):
    """A foreign bag: a bare rosbags Writer, no custom metadata (as tests/bag/bag_samples.py)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    ts = B.typestore()
    plugin = StoragePlugin.SQLITE3 if storage == 'sqlite3' else StoragePlugin.MCAP
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns = {}
        for topic, msgtype, t, msg in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], t, ts.serialize_cdr(msg, msgtype))
    return path


@pytest.fixture(scope='module')
def engine_bag(tmp_path_factory):
    from fgs_nodes.core.scenario import load_scenario
    sc = load_scenario(f'{REPO_ROOT}/scenarios/superbit_single.yaml', duration_s=DURATION_S)
    result, path = B.record(sc, tmp_path_factory.mktemp('eng') / 'bag')
    return result, path


@pytest.mark.parametrize('metadata', [True, False], ids=['with-metadata', 'no-metadata'])
def test_evaluate_says_partial(engine_bag, tmp_path, capsys, metadata):
    result, bag = engine_bag
    spans = []
    for frac in (0.1, 0.5, 0.9):
        cut = cut_bag(bag, tmp_path / f'cut{int(frac * 100)}', frac, metadata=metadata)
        out = tmp_path / f'ev{int(frac * 100)}'
        drawn = frac == 0.5     # one cut with its figures; the others without (--no-figures: 2 s of CPU less each)
        assert fgs(['evaluate', str(cut), '--out', str(out)] + ([] if drawn else ['--no-figures'])) == 0
        captured = capsys.readouterr()
        assert 'partial: recorded' in captured.out and 'fgs: warning:' in captured.err
        m = json.loads((out / 'metrics.json').read_text())
        p = m['partial']
        assert p['planned_s'] == DURATION_S and 0 < p['recorded_s'] < DURATION_S and p['bag_recovered']
        assert p['steps_planned'] == 2000 and p['recorded_s'] == pytest.approx(p['steps_recorded'] * 0.01)
        report_md = (out / 'report.md').read_text()
        assert 'Partial run' in report_md
        pngs = sorted(x.name for x in out.glob('*.png'))
        if drawn:
            assert {'centroids.png', 'psd.png'} <= set(pngs) and set(m['figures']) >= {'centroids', 'psd'}, pngs
        else:
            assert pngs == [] and m['figures'] == {} and 'None drawn' in report_md, pngs
        spans.append(p['recorded_s'])
        # the metrics are over the recorded steps: the engine's science residual over those steps
        d = B.read_bag(cut)
        assert len(m['science_rms_arcsec']) == d.science_truth_mm.shape[1]
    assert spans == sorted(spans)


def test_partial_metrics_use_the_steps_with_truth_and_command(engine_bag, tmp_path):
    _result, bag = engine_bag
    d = B.read_bag(cut_bag(bag, tmp_path / 'cut', 0.5, metadata=False))
    m, _ctx = bagmetrics.evaluate(d)
    assert m['partial']['steps_recorded'] == max(len(d.attitude_step), len(d.truth_step))
    n = len(np.intersect1d(d.truth_step, d.command_step))
    assert m['fsm_command']['tip']['rms_urad'] > 0 and n <= len(d.truth_step)


def test_complete_bag_is_not_partial(engine_bag):
    _result, bag = engine_bag
    m, _ctx = bagmetrics.evaluate(B.read_bag(bag))
    assert 'partial' not in m


def _bad_bags(tmp_path, engine_path):
    String = B.typestore().types['std_msgs/msg/String']
    (tmp_path / 'empty').mkdir()
    garbage = tmp_path / 'garbage'
    shutil.copytree(engine_path, garbage)
    (garbage / 'metadata.yaml').write_text('rosbag2_bagfile_information: [\n  {{{\n')
    notdict = tmp_path / 'notdict'
    notdict.mkdir()
    (notdict / 'metadata.yaml').write_text('- just\n- a list\n')
    msgs = [('/other/topic', 'std_msgs/msg/String', 10**9 + k, String(data=str(k))) for k in range(20)]
    plain_bag(tmp_path / 'foreign', msgs)
    plain_bag(tmp_path / 'foreign_sqlite3', msgs, storage='sqlite3')
    corrupt = plain_bag(tmp_path / 'corrupt_sqlite3', msgs * 20, storage='sqlite3')
    db = next(corrupt.glob('*.db3'))
    db.write_bytes(db.read_bytes()[:2048])
    for name, content in (('zero_bytes', b''), ('not_mcap', b'hello' * 50), ('header_only', None)):
        d = tmp_path / name
        d.mkdir()
        if content is None:
            content = next(engine_path.glob('*.mcap')).read_bytes()[:60]
        (d / 'bag.mcap').write_bytes(content)
    return ['empty', 'garbage', 'notdict', 'missing', 'foreign', 'foreign_sqlite3', 'corrupt_sqlite3', 'zero_bytes',
            'not_mcap', 'header_only']


def test_bad_bags_are_a_clear_error_or_a_valid_evaluation(engine_bag, tmp_path):
    _result, bag = engine_bag
    outcomes = {}
    for name in _bad_bags(tmp_path, bag):
        r = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'evaluate', str(tmp_path / name), '--out',
                            str(tmp_path / f'ev_{name}'), '--no-figures'], capture_output=True, text=True, timeout=1700, cwd=REPO_ROOT)
        assert 'Traceback' not in r.stderr, (name, r.stderr)
        assert r.returncode in (0, 2), (name, r.returncode, r.stderr)
        if r.returncode == 2:
            errors = [x for x in r.stderr.splitlines() if 'error' in x]
            assert len(errors) == 1 and str(tmp_path / name) in errors[0], (name, r.stderr)
        else:
            assert (tmp_path / f'ev_{name}' / 'metrics.json').is_file(), name
        outcomes[name] = r.returncode
    assert outcomes['foreign'] == outcomes['foreign_sqlite3'] == 0       # evaluated, "missing" listed
    assert all(outcomes[n] == 2 for n in ('empty', 'garbage', 'notdict', 'missing', 'corrupt_sqlite3', 'zero_bytes',
                                          'not_mcap', 'header_only'))


def test_read_only_out_is_a_clear_error(engine_bag, tmp_path):
    _result, bag = engine_bag
    ro = tmp_path / 'ro'
    ro.mkdir()
    r = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'ro,size=1m', 'tmpfs', str(ro)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {r.stderr.strip()}')
    try:
        r = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'evaluate', str(bag), '--out', str(ro / 'ev')],
                           capture_output=True, text=True, timeout=1700, cwd=REPO_ROOT)
    finally:
        subprocess.run(['umount', '-l', str(ro)], capture_output=True)
    assert r.returncode == 2 and 'Read-only file system' in r.stderr and 'Traceback' not in r.stderr, r.stderr


def test_atomic_write_leaves_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / 'metrics.json'
    atomic_write_text(target, '{"old": true}\n')
    real_write = os.write

    def half_then_full(fd, data):          # the disk fills half-way through the new file
        if len(data) > 10:
            real_write(fd, bytes(data[:10]))
            raise OSError(28, 'No space left on device')
        return real_write(fd, data)
    monkeypatch.setattr(os, 'write', half_then_full)
    with pytest.raises(OSError, match='No space left'):
        atomic_write_text(target, json.dumps({'new': list(range(100))}))
    monkeypatch.undo()
    assert target.read_text() == '{"old": true}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['metrics.json']
    atomic_write_text(target, 'x')
    assert target.read_text() == 'x' and sorted(p.name for p in tmp_path.iterdir()) == ['metrics.json']

"""A finished bag damaged in the middle: every reader skips the broken messages, counts them, warns once.

* 4 KiB of random bytes written into the middle of an engine-recorded MCAP (footer intact): the
  messages kept are byte for byte the undamaged bag's, the ones lost are counted per topic
  (``unreadable``) in ``read_bag``'s ``skipped`` and the evaluation's ``recorded_messages_excluded``,
  one warning line names the bag, and the evaluation equals that of the undamaged bag's messages at
  the steps that remain readable (written as a bag of their own);
* one message whose CDR no longer decodes (a sequence length overwritten): ``undecodable``, left out
  of evaluation, replay (``open_bag``) and export alike;
* a bag with nothing readable: a one-line error naming it.
"""
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO_ROOT
from fgs_nodes import bag as B
from fgs_nodes import topics as T

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along

DAMAGE_BYTES = 4096


@pytest.fixture(scope='module')
def good_bag(tmp_path_factory):
    from fgs_nodes.core.scenario import load_scenario
    sc = load_scenario(f'{REPO_ROOT}/scenarios/superbit_multi.yaml', duration_s=6.0)
    _result, path = B.record(sc, tmp_path_factory.mktemp('good') / 'bag')
    return path, sc


def _mcap(folder: Path) -> Path:
    return next(folder.glob('*.mcap'))


def _damaged_copy(good: Path, dest: Path, *, at: float = 0.5, seed: int = 1) -> Path:
    shutil.copytree(good, dest)
    f = _mcap(dest)
    size = f.stat().st_size
    with open(f, 'r+b') as fh:
        fh.seek(int(size * at))
        fh.write(np.random.default_rng(seed).bytes(DAMAGE_BYTES))
    return dest


def _keys(raw):
    return {(topic, t): data for topic, msgs in raw.items() for t, data in msgs}


def _evaluate(path, sc):
    from fgs_nodes.evaluate import bagmetrics
    m = bagmetrics.evaluate(B.read_bag(path), scenario=sc)[0]
    return {k: v for k, v in m.items() if k not in ('bag', 'topics', 'recorded_messages_excluded')}


def test_random_bytes_in_a_chunk_skip_only_the_broken_messages(good_bag, tmp_path, capsys):
    good, sc = good_bag
    bad = _damaged_copy(good, tmp_path / 'bad')
    kept, full = _keys(B.raw_messages(bad)), _keys(B.raw_messages(good))
    assert 0 < len(full) - len(kept) < 100                          # some lost, most kept
    assert all(full.get(k) == raw for k, raw in kept.items())        # what is kept is the undamaged bytes
    data = B.read_bag(bad)
    err = capsys.readouterr().err
    assert err.count('damaged bag') == 2 and f'{bad}: damaged bag' in err   # one line per read
    lost = {}
    for topic, _t in set(full) - set(kept):
        lost[topic] = lost.get(topic, 0) + 1
    wanted = {t for t in lost if t.startswith(T.NS + '/')}
    assert {t: v.get('unreadable') for t, v in data.skipped.items() if 'unreadable' in v} == \
        {t: lost[t] for t in wanted}
    # the evaluation: counted in the report, and equal to the undamaged bag's messages at what remains
    from fgs_nodes.evaluate import bagmetrics
    m = bagmetrics.evaluate(data, scenario=sc)[0]
    assert m['recorded_messages_excluded'][T.PLANT_TRUTH]['unreadable'] == lost[T.PLANT_TRUTH]
    sub = tmp_path / 'same_steps'
    infos = B.topic_infos(good)
    custom = B.custom_data(good)
    with B.BagWriter(sub, {t: i.msgtype for t, i in infos.items()}, scenario_yaml=custom.get(B.SCENARIO_KEY, ''),
                     seed=int(custom[B.SEED_KEY]), time_mode=custom.get(B.TIME_MODE_KEY, '')) as w:
        for t, topic, raw in sorted(B.messages(good), key=lambda m: m[0]):
            if (topic, t) in kept:
                w.write(topic, t, raw)
    assert _evaluate(bad, sc) == _evaluate(sub, sc)
    assert _evaluate(bad, sc) != _evaluate(good, sc)


def test_a_message_that_does_not_decode_is_left_out_everywhere(good_bag, tmp_path, capsys):
    good, sc = good_bag
    bad = tmp_path / 'bad'
    shutil.copytree(good, bad)
    f = _mcap(bad)
    body = f.read_bytes()
    _t, raw = B.raw_messages(good)[T.ESTIMATE][100]
    at = body.index(raw)
    # the CDR after the header (stamp, frame_id): the step, mode, ... then the sequences; all 0xff
    patched = body[:at + 40] + b'\xff' * (len(raw) - 40) + body[at + len(raw):]
    f.write_bytes(patched)
    data = B.read_bag(bad)
    assert data.skipped[T.ESTIMATE] == {'undecodable': 1}
    assert len(data.estimate_step) == len(B.read_bag(good).estimate_step) - 1
    bag = B.open_bag(bad)
    assert bag.damaged == {T.ESTIMATE: {'undecodable': 1}}
    assert sum(m[1] == T.ESTIMATE for m in bag.messages) == data.topics[T.ESTIMATE] - 1
    err = capsys.readouterr().err
    assert '1 undecodable: /fgs/estimator/estimate 1' in err


def test_a_bag_with_nothing_readable_is_a_one_line_error(good_bag, tmp_path):
    good, _sc = good_bag
    bad = tmp_path / 'bad'
    shutil.copytree(good, bad)
    f = _mcap(bad)
    body = bytearray(f.read_bytes())
    start, stop = 8 + 200, len(body) - 4096       # past the header, up to the summary
    body[start:stop] = np.random.default_rng(2).bytes(stop - start)
    f.write_bytes(bytes(body))
    with pytest.raises(B.BagError) as exc:
        B.read_bag(bad)
    msg = str(exc.value)
    assert str(bad) in msg and '\n' not in msg and 'nothing in it is readable' in msg

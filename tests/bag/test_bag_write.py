"""fgs_nodes.bag.write: BagWriter round-trips every FGS topic byte for byte (and field for field), stores
the run's custom metadata, refuses to overwrite; write_result -> read_bag gives back the engine Result's
arrays exactly (stamps within the 1 ns rounding of the bag's integer nanoseconds)."""
import os

import numpy as np
import pytest

from bag_samples import sample
from fgs_nodes import bag as B
from fgs_nodes import topics as T
from fgs_nodes.core.engine import run
from fgs_nodes.core.model import camera_params
from fgs_nodes.core.scenario import load_scenario

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CAMERAS = ('fsc1', 'fsc2', 'rsc')
N_PER_TOPIC = 3
STAMP_TOL_S = 1e-9   # a bag stamp is t rounded to the ns, read back as sec + nanosec * 1e-9


@pytest.fixture
def written(tmp_path):
    """A BagWriter bag with N_PER_TOPIC sample messages on every FGS topic: (path, {topic: [(t, raw, msg)]}).

    The first message of each topic goes through ``write_msg`` (serialised by the writer), the rest as raw bytes.
    """
    ts = B.typestore()
    topics = T.all_topics(CAMERAS)
    sent = {t: [] for t in topics}
    with B.BagWriter(tmp_path / 'bag', topics, scenario_yaml='name: x\n', seed=7, time_mode='lockstep') as w:
        for i in range(N_PER_TOPIC):
            for j, (topic, ty) in enumerate(topics.items()):
                msg = sample(ts, ty, seed=10 * i + j)
                t = 1_000_000_000 * (i + 1) + j
                raw = bytes(ts.serialize_cdr(msg, ty))
                if i == 0:
                    w.write_msg(topic, t, msg)
                else:
                    w.write(topic, t, raw)
                sent[topic].append((t, raw, msg))
        assert w.counts == {t: N_PER_TOPIC for t in topics}
    assert not w.is_open
    return tmp_path / 'bag', sent


def test_every_topic_round_trips_bytes_and_fields(written):
    path, sent = written
    raw = B.raw_messages(path)
    assert set(raw) == set(sent) == set(T.all_topics(CAMERAS))
    for topic, rows in sent.items():
        assert raw[topic] == [(t, r) for t, r, _ in rows], topic
    ts = B.typestore()
    msgs = B.read_messages(path)
    for topic, rows in sent.items():
        ty = T.all_topics(CAMERAS)[topic]
        assert [bytes(ts.serialize_cdr(m, ty)) for m in msgs[topic]] == [r for _, r, _ in rows], topic
        for m, (_, _, orig) in zip(msgs[topic], rows):
            first = 'clock' if topic == T.CLOCK else 'header' if hasattr(orig, 'header') else None
            if first:
                stamp = getattr(getattr(m, first), 'stamp', getattr(m, first))
                want = getattr(getattr(orig, first), 'stamp', getattr(orig, first))
                assert (stamp.sec, stamp.nanosec) == (want.sec, want.nanosec), topic
    assert B.topic_counts(path) == {t: N_PER_TOPIC for t in sent}


def test_raw_stamp_matches_the_decoded_header(written):
    path, sent = written
    from fgs_nodes.core.timebase import stamp_ns as stamp_ns_of
    for topic, rows in sent.items():
        for _t, raw, msg in rows:
            if topic == T.SCENARIO:
                continue
            stamp = (msg.clock if topic == T.CLOCK else msg.stamp if topic == T.APPLIED_PARAMETERS  # Time first
                     else msg.header.stamp)
            assert B.stamp_ns(raw) == stamp_ns_of(stamp), topic


def test_custom_metadata_written(written):
    path, _ = written
    meta = B.read_metadata(path)
    assert (meta.storage, meta.scenario_yaml, meta.seed, meta.time_mode) == ('mcap', 'name: x\n', 7, 'lockstep')
    assert meta.message_count == N_PER_TOPIC * len(T.all_topics(CAMERAS))


def test_writer_refuses_an_existing_folder_unless_overwrite(written):
    path, _ = written
    with pytest.raises(FileExistsError, match='exists'):
        B.BagWriter(path, {T.CLOCK: T.MSG_TYPES[T.CLOCK]})
    with B.BagWriter(path, {T.CLOCK: T.MSG_TYPES[T.CLOCK]}, overwrite=True):
        pass
    assert B.topic_counts(path) == {T.CLOCK: 0}
    assert B.read_metadata(path).custom == {}


@pytest.fixture(scope='module')
def engine_run():
    sc = load_scenario(os.path.join(REPO, 'scenarios', 'superbit_single_rsc.yaml'), duration_s=2.0)
    return run(sc)


@pytest.mark.parametrize('include_scenario', [True, False])
def test_write_result_then_read_bag_gives_the_result(engine_run, tmp_path, include_scenario):
    r = engine_run
    path = B.write_result(r, tmp_path / 'bag', include_scenario=include_scenario)
    d = B.read_bag(path)
    K = len(r.t_s)
    for steps in (d.attitude_step, d.truth_step, d.estimate_step, d.command_step, d.state_step):
        assert (steps == np.arange(K)).all()
    for t in (d.attitude_t_s, d.truth_t_s, d.estimate_t_s, d.command_t_s, d.state_t_s):
        assert np.abs(t - r.t_s).max() <= STAMP_TOL_S
    exact = {'attitude_rad': r.attitude_rad, 'command_rad': r.command_rad, 'integral_mm_s': r.integral_mm_s,
             'fsm_rad': r.fsm_rad, 'truth_fsm_rad': r.fsm_rad, 'estimate_mm': r.estimate_mm,
             'estimate_valid': r.estimate_valid, 'weights': r.weights, 'ages_s': r.ages_s,
             'camera_truth_mm': r.camera_truth_mm, 'science_truth_mm': r.science_truth_mm}
    for name, want in exact.items():
        np.testing.assert_array_equal(getattr(d, name), want, err_msg=name)
    assert d.truth_camera_names == list(r.scenario.cameras)
    assert d.estimate_mode == r.scenario.nodes['estimator']['mode']
    params = {c.name: c for c in camera_params(r.scenario)}
    assert set(d.cameras) == set(r.cameras)
    for n, rec in r.cameras.items():
        got = d.cameras[n]
        assert (got.name, got.camera_id, got.role) == (rec.name, rec.camera_id, rec.role) == \
            (n, params[n].camera_id, params[n].role)
        for f in ('frame_seq', 'valid', 'x_px', 'y_px', 'x_mm', 'y_mm', 'exposure_s'):
            np.testing.assert_array_equal(getattr(got, f), getattr(rec, f), err_msg=f'{n}.{f}')
        assert np.abs(got.stamp_s - rec.stamp_s).max() <= STAMP_TOL_S
        assert got.step is None and rec.step is not None
    rsc = list(r.scenario.cameras).index('rsc')
    np.testing.assert_array_equal(d.roll_sensor_x_px, r.camera_truth_mm[:, rsc, 0] / params['rsc'].pixel_mm)
    assert d.has_scenario is include_scenario
    assert (T.SCENARIO in d.topics) is include_scenario
    if include_scenario:
        assert B.bag_scenario(path).to_yaml() == r.scenario.to_yaml()
        assert B.read_metadata(path).seed == r.scenario.seed
    else:
        with pytest.raises(B.BagError, match='no scenario'):
            B.bag_scenario(path)


def test_write_result_refuses_to_overwrite(engine_run, tmp_path):
    B.write_result(engine_run, tmp_path / 'bag')
    with pytest.raises(FileExistsError):
        B.write_result(engine_run, tmp_path / 'bag')
    B.write_result(engine_run, tmp_path / 'bag', overwrite=True)
    assert B.topic_counts(tmp_path / 'bag')[T.PLANT_TRUTH] == len(engine_run.t_s)


@pytest.mark.parametrize('scenario,rsc', [('superbit_multi.yaml', False), ('superbit_single_rsc.yaml', True)])
def test_plant_truth_carries_no_nan_without_a_roll_sensor(tmp_path, scenario, rsc):
    """A topic carries no NaN: without a roll star camera the truth's roll sensor reading is 0 and flagged not
    valid (the arrays read from the bag keep NaN there, meaning none)."""
    r = run(load_scenario(os.path.join(REPO, 'scenarios', scenario), duration_s=1.0))
    path = B.write_result(r, tmp_path / 'bag')
    msgs = B.read_messages(path)[T.PLANT_TRUTH]
    assert len(msgs) == 100
    assert all(np.isfinite(m.roll_sensor_x_px) and bool(m.roll_sensor_valid) is rsc for m in msgs)
    if not rsc:
        assert all(m.roll_sensor_x_px == 0.0 for m in msgs)
        assert np.isnan(B.read_bag(path).roll_sensor_x_px).all()
    else:
        assert np.isfinite(B.read_bag(path).roll_sensor_x_px).all()


@pytest.mark.parametrize('flush_every', [None, 250])
def test_the_inlined_message_write_gives_rosbags_own_bytes(tmp_path, flush_every):
    """BagWriter writes each message record itself (``_append``); the MCAP file must be byte for byte what rosbags'
    own ``Writer.write`` makes of the same messages: 6000 messages of every FGS topic (past rosbags' 1 MiB chunk),
    with and without explicit flushes (chunks closed early, as the recorder's crash safety does)."""
    ts = B.typestore()
    topics = T.all_topics(CAMERAS)
    raws = {topic: [bytes(ts.serialize_cdr(sample(ts, ty, seed=s), ty)) for s in range(3)]
            for topic, ty in topics.items()}
    files = {}
    for fast in (True, False):
        w = B.BagWriter(tmp_path / str(fast) / 'bag', topics, seed=3, time_mode='lockstep')   # same name: same metadata
        assert w._fast                     # rosbags 0.11's MCAP writer: the inlined path is taken
        w._fast = fast
        for i in range(6000):
            topic = list(topics)[i % len(topics)]
            w.write(topic, 1_000_000 * (i // 3) + (7 if i % 5 == 0 else 0), raws[topic][i % 3])
            if flush_every and i % flush_every == 0:
                w.flush()
        w.close()
        files[fast] = (tmp_path / str(fast) / 'bag' / 'bag.mcap').read_bytes()
    assert len(files[True]) > 2 ** 20
    assert files[True] == files[False]

"""fgs_nodes.cdr: the nodes' in-place readers of raw CDR against rclpy's serialisation (and rosbags' big-endian)."""
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message

from fgs_msgs import msg as M
from fgs_nodes import cdr
from fgs_nodes.bag.typestore import typestore

# frame_id lengths 0..9 move every later field across each alignment; names of 1..6 characters likewise
CASES = [(fid, names) for fid in ('', 'a', 'fs', 'fsm', 'fsc1', 'focal_plane', 'x' * 9)
         for names in ((), ('fsc1',), ('a', 'bb', 'ccc'), ('fsc1', 'fsc2', 'rsc', 'sixsix'))]


def _floats(rng, n):
    v = list(rng.normal(0, 1e-3, n))
    if n:
        v[0] = math.nan if rng.random() < 0.3 else v[0]     # a topic can carry a NaN: the nodes check it
    return v


def _header(m, rng, frame_id):
    m.header.stamp = Time(sec=int(rng.integers(0, 2**31 - 1)), nanosec=int(rng.integers(0, 10**9)))
    m.header.frame_id = frame_id


def _same(a, b):
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))


def _assert_view(view, expected: dict):
    for k, v in expected.items():
        got = getattr(view, k)
        if isinstance(v, (list, tuple)):
            assert len(got) == len(v) and all(map(_same, got, v)), (k, got, v)
        else:
            assert _same(got, v), (k, got, v)


@pytest.mark.parametrize('frame_id,names', CASES)
def test_every_reader_gives_the_fields_rclpy_serialised(frame_id, names):
    rng = np.random.default_rng(len(frame_id) * 10 + len(names))
    a = M.Attitude()
    _header(a, rng, frame_id)
    a.step = int(rng.integers(0, 2**63))
    a.pitch_rad, a.cross_pitch_rad, a.roll_rad = _floats(rng, 3)
    _assert_view(cdr.attitude(serialize_message(a)),
                 dict(sec=a.header.stamp.sec, nanosec=a.header.stamp.nanosec, step=a.step, pitch_rad=a.pitch_rad,
                      cross_pitch_rad=a.cross_pitch_rad, roll_rad=a.roll_rad))
    s = M.FsmState()
    _header(s, rng, frame_id)
    s.step = int(rng.integers(0, 2**40))
    s.tip_rad, s.tilt_rad = _floats(rng, 2)
    _assert_view(cdr.fsm_state(serialize_message(s)),
                 dict(sec=s.header.stamp.sec, nanosec=s.header.stamp.nanosec, step=s.step, tip_rad=s.tip_rad,
                      tilt_rad=s.tilt_rad))
    e = M.Estimate()
    _header(e, rng, frame_id)
    e.step, e.mode, e.valid = int(rng.integers(0, 2**40)), int(rng.integers(0, 4)), bool(rng.random() < 0.5)
    e.x_mm, e.y_mm = _floats(rng, 2)
    e.camera_names = list(names)
    e.weights = _floats(rng, len(names))
    e.ages_s = _floats(rng, len(names))
    e.roll_rad, e.roll_valid = 1e-4, True
    _assert_view(cdr.estimate(serialize_message(e)),
                 dict(sec=e.header.stamp.sec, nanosec=e.header.stamp.nanosec, step=e.step, mode=e.mode,
                      valid=e.valid, x_mm=e.x_mm, y_mm=e.y_mm))
    e.roll_rad, e.roll_valid = float(_floats(rng, 1)[0]), bool(rng.random() < 0.5)
    _assert_view(cdr.estimate_roll(serialize_message(e)),
                 dict(sec=e.header.stamp.sec, nanosec=e.header.stamp.nanosec, step=e.step, roll_rad=e.roll_rad,
                      roll_valid=e.roll_valid))
    r = M.RollState()
    _header(r, rng, frame_id)
    r.step = int(rng.integers(0, 2**40))
    r.roll_rad, r.position_rad, r.rate_rad_per_s = _floats(rng, 3)
    _assert_view(cdr.roll_state(serialize_message(r)),
                 dict(sec=r.header.stamp.sec, nanosec=r.header.stamp.nanosec, step=r.step, roll_rad=r.roll_rad,
                      position_rad=r.position_rad, rate_rad_per_s=r.rate_rad_per_s))
    t = M.PlantTruth()
    _header(t, rng, frame_id)
    t.step = int(rng.integers(0, 2**40))
    t.fsm_tip_rad, t.fsm_tilt_rad = _floats(rng, 2)
    t.camera_names = list(names)
    t.camera_x_mm, t.camera_y_mm = _floats(rng, len(names)), _floats(rng, len(names))
    t.science_x_mm, t.science_y_mm = _floats(rng, 16), _floats(rng, 16)
    _assert_view(cdr.plant_truth(serialize_message(t)),
                 dict(sec=t.header.stamp.sec, nanosec=t.header.stamp.nanosec, step=t.step,
                      fsm_tip_rad=t.fsm_tip_rad, fsm_tilt_rad=t.fsm_tilt_rad, camera_names=tuple(names),
                      camera_x_mm=t.camera_x_mm.tolist(), camera_y_mm=t.camera_y_mm.tolist()))


@pytest.mark.parametrize('frame_id', ['', 'fsm', 'focal_plane'])
def test_big_endian_cdr_is_read_as_well(frame_id):
    """rmw_fastrtps writes the host's order; a big-endian writer's bytes (rosbags' serialiser) read the same."""
    ts = typestore()
    Header, Stamp = ts.types['std_msgs/msg/Header'], ts.types['builtin_interfaces/msg/Time']
    PT = ts.types['fgs_msgs/msg/PlantTruth']
    m = PT(header=Header(stamp=Stamp(sec=7, nanosec=8), frame_id=frame_id), step=123, fsm_tip_rad=1e-5,
           fsm_tilt_rad=-2e-5, camera_names=['fsc1', 'fsc2'], camera_x_mm=np.array([0.1, 0.2]),
           camera_y_mm=np.array([0.3, 0.4]), science_x_mm=np.zeros(3), science_y_mm=np.ones(3),
           roll_sensor_x_px=0.0, roll_sensor_valid=False)
    raw = bytes(ts.serialize_cdr(m, 'fgs_msgs/msg/PlantTruth', little_endian=False))
    assert raw[1] == 0
    assert cdr.plant_truth(raw) == (7, 8, 123, 1e-5, -2e-5, ('fsc1', 'fsc2'), (0.1, 0.2), (0.3, 0.4))
    A = ts.types['fgs_msgs/msg/Attitude']
    a = A(header=Header(stamp=Stamp(sec=1, nanosec=2), frame_id=frame_id), step=9, pitch_rad=1.0,
          cross_pitch_rad=2.0, roll_rad=3.0)
    assert cdr.attitude(bytes(ts.serialize_cdr(a, 'fgs_msgs/msg/Attitude', little_endian=False))) == (1, 2, 9, 1.0, 2.0,
                                                                                                     3.0)


@pytest.mark.parametrize('reader', [cdr.attitude, cdr.fsm_state, cdr.estimate, cdr.estimate_roll, cdr.roll_state,
                                    cdr.plant_truth])
def test_truncated_bytes_are_a_cdr_error_not_a_wrong_value(reader):
    t = M.PlantTruth()
    t.header.frame_id = 'focal_plane'
    t.camera_names = ['fsc1', 'fsc2']
    t.camera_x_mm, t.camera_y_mm = [0.1, 0.2], [0.3, 0.4]
    full = {cdr.attitude: M.Attitude(), cdr.fsm_state: M.FsmState(), cdr.estimate: M.Estimate(),
            cdr.estimate_roll: M.Estimate(), cdr.roll_state: M.RollState(), cdr.plant_truth: t}[reader]
    full.header.frame_id = 'focal_plane'
    raw = serialize_message(full)
    reader(raw)
    for n in (0, 3, 15, 20, len(raw) // 2):
        with pytest.raises(cdr.CdrError):
            reader(raw[:n])


@pytest.mark.parametrize('frame_id,names', CASES)
def test_every_encoder_gives_bytes_rclpy_reads_back_as_the_fields(frame_id, names):
    """The nodes publish these bytes as they are: rclpy (the typed subscribers) must read exactly the fields."""
    rng = np.random.default_rng(100 + len(frame_id) * 10 + len(names))
    sec, ns = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 10**9))

    def check(raw, cls, fields):
        m = deserialize_message(raw, cls)
        assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (sec, ns, frame_id)
        for k, v in fields.items():
            got = getattr(m, k)
            got = got.tolist() if hasattr(got, 'tolist') else got
            if isinstance(v, (list, tuple)):
                assert len(got) == len(v) and all(map(_same, got, v)), (k, got, v)
            else:
                assert _same(got, v), (k, got, v)

    step = int(rng.integers(0, 2**63))
    f = _floats(rng, 4)
    check(cdr.FixedEncoder(frame_id, 'Q3d').pack(sec, ns, step, *f[:3]), M.Attitude,
          dict(step=step, pitch_rad=f[0], cross_pitch_rad=f[1], roll_rad=f[2]))
    check(cdr.FixedEncoder(frame_id, 'Q2d').pack(sec, ns, step, *f[:2]), M.FsmState,
          dict(step=step, tip_rad=f[0], tilt_rad=f[1]))
    check(cdr.FixedEncoder(frame_id, 'Q4d').pack(sec, ns, step, *f), M.FsmCommand,
          dict(step=step, tip_rad=f[0], tilt_rad=f[1], integral_x_mm_s=f[2], integral_y_mm_s=f[3]))
    check(cdr.FixedEncoder(frame_id, 'Q3d?').pack(sec, ns, step, *f[:3], True), M.RollCommand,
          dict(step=step, roll_command_rad=f[0], roll_error_rad=f[1], integral_rad_s=f[2], held=True))
    check(cdr.FixedEncoder(frame_id, 'Q3d').pack(sec, ns, step, *f[:3]), M.RollState,
          dict(step=step, roll_rad=f[0], position_rad=f[1], rate_rad_per_s=f[2]))
    w, a = _floats(rng, len(names)), _floats(rng, len(names))
    raw = cdr.EstimateEncoder(frame_id, names).pack(sec, ns, step, 2, True, f[0], f[1], w, a, f[2], True)
    check(raw, M.Estimate, dict(step=step, mode=2, valid=True, x_mm=f[0], y_mm=f[1], camera_names=list(names),
                                weights=w, ages_s=a, roll_rad=f[2], roll_valid=True))
    _assert_view(cdr.estimate(raw), dict(sec=sec, nanosec=ns, step=step, mode=2, valid=True, x_mm=f[0], y_mm=f[1]))
    _assert_view(cdr.estimate_roll(raw), dict(sec=sec, nanosec=ns, step=step, roll_rad=f[2], roll_valid=True))
    for n_sci in (0, 1, 16):
        x, y, sx, sy = (_floats(rng, k) for k in (len(names), len(names), n_sci, n_sci))
        raw = cdr.PlantTruthEncoder(frame_id, names, n_sci).pack(sec, ns, step, f[0], f[1], x, y, sx, sy, f[3],
                                                                  bool(n_sci))
        check(raw, M.PlantTruth, dict(step=step, fsm_tip_rad=f[0], fsm_tilt_rad=f[1], camera_names=list(names),
                                      camera_x_mm=x, camera_y_mm=y, science_x_mm=sx, science_y_mm=sy,
                                      roll_sensor_x_px=f[3], roll_sensor_valid=bool(n_sci)))
        v = cdr.plant_truth(raw)
        assert v.camera_names == tuple(names) and v.step == step


@pytest.mark.parametrize('frame_id', ['', 'x', 'focal_plane'])
@pytest.mark.parametrize('node_name', ['', 'a', 'fsc1', 'camera_seven'])
def test_a_step_ack_encoding_reads_back_in_rclpy_and_in_the_recorders_reader(frame_id, node_name):
    from fgs_nodes import bag as B
    raw = cdr.StepAckEncoder(node_name, frame_id).pack(12, 34, 2**40 + 5, 77)
    m = deserialize_message(raw, M.StepAck)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id, m.node_name, m.step,
            m.frames_published) == (12, 34, frame_id, node_name, 2**40 + 5, 77)
    v = B.step_ack_fields(raw)
    assert (v.node_name, v.step, v.frames_published, B.stamp_ns(raw)) == (node_name, 2**40 + 5, 77, 12 * 10**9 + 34)


def test_an_encoder_refuses_arrays_of_another_length():
    e = cdr.PlantTruthEncoder('focal_plane', ('fsc1', 'fsc2'), 3)
    e.pack(1, 2, 3, 0.0, 0.0, [1.0, 2.0], [1.0, 2.0], [0.0] * 3, [0.0] * 3, 0.0, False)
    with pytest.raises(ValueError, match='3 values for a sequence of 2'):
        e.pack(1, 2, 3, 0.0, 0.0, [1.0, 2.0, 3.0], [1.0, 2.0], [0.0] * 3, [0.0] * 3, 0.0, False)
    with pytest.raises(ValueError, match='1 weights and 2 ages for 2 inputs'):
        cdr.EstimateEncoder('focal_plane', ('fsc1', 'fsc2')).pack(1, 2, 3, 1, True, 0.0, 0.0, [1.0], [0.1, 0.2],
                                                                  0.0, False)


# -- lockstep blocks (fgs_msgs/StepBlock) --------------------------------------------------------------------------

@pytest.mark.parametrize('topic', ['', '/fgs/plant/truth', '/fgs/fsm/state', '/fgs/estimator/estimate', 'x' * 7])
@pytest.mark.parametrize('n', [1, 2, 7])
def test_a_step_block_carries_each_message_as_published_and_rclpy_reads_its_fields(topic, n):
    rng = np.random.default_rng(n * 100 + len(topic))
    msgs = []
    for i in range(n):
        s = M.FsmState()
        _header(s, rng, 'f' * i)          # messages of different lengths and alignments
        s.step, (s.tip_rad, s.tilt_rad) = 40 + i, _floats(rng, 2)
        msgs.append(serialize_message(s))
    raw = cdr.StepBlockEncoder(topic).pack(msgs)
    m = deserialize_message(raw, M.StepBlock)
    first = deserialize_message(msgs[0], M.FsmState)
    assert (m.topic, m.first_step, list(m.sizes)) == (topic, 40, [len(b) for b in msgs])
    assert m.header.stamp == first.header.stamp and bytes(m.data) == b''.join(msgs)
    v = cdr.step_block(raw)
    assert (v.sec, v.nanosec, v.topic, v.first_step) == (first.header.stamp.sec, first.header.stamp.nanosec, topic, 40)
    assert v.messages == tuple(msgs)
    assert [cdr.step_of(b) for b in v.messages] == list(range(40, 40 + n))
    # rclpy's own serialisation of a block reads the same
    assert cdr.step_block(serialize_message(m)) == v


def test_a_step_block_whose_sizes_do_not_add_up_or_that_is_cut_short_is_a_cdr_error():
    good = serialize_message(M.StepBlock(topic='/fgs/fsm/state', first_step=3, sizes=[3, 2], data=b'abcde'))
    assert cdr.step_block(good).messages == (b'abc', b'de')
    bad = serialize_message(M.StepBlock(topic='/fgs/fsm/state', first_step=3, sizes=[3, 3], data=b'abcde'))
    with pytest.raises(cdr.CdrError, match='sizes add up to 6, data holds 5'):
        cdr.step_block(bad)
    for cut in (0, 15, 30, len(good) - 1):
        with pytest.raises(cdr.CdrError):
            cdr.step_block(good[:cut])
    with pytest.raises(cdr.CdrError):
        cdr.StepBlockEncoder('/t').pack([b'\x00\x01\x00\x00' + bytes(8)])   # no room for a step


@pytest.mark.parametrize('frame_id', [fid for fid, _ in CASES[::4]])
def test_a_centroid_reads_as_rclpy_serialised_it_and_its_encoding_reads_back_in_rclpy(frame_id):
    rng = np.random.default_rng(7 + len(frame_id))
    c = M.Centroid()
    _header(c, rng, frame_id)
    c.camera_id, c.role, c.frame_seq, c.valid = 2, 3, int(rng.integers(0, 2**32)), True
    c.x_px, c.y_px, c.x_mm, c.y_mm = _floats(rng, 4)
    c.exposure_start = Time(sec=int(rng.integers(0, 2**31 - 1)), nanosec=int(rng.integers(0, 10**9)))
    c.exposure_s, c.snr, c.flux_e = rng.random(3).tolist()
    c.mode = 2
    fields = dict(sec=c.header.stamp.sec, nanosec=c.header.stamp.nanosec, camera_id=2, role=3,
                  frame_seq=c.frame_seq, valid=True, x_px=c.x_px, y_px=c.y_px, x_mm=c.x_mm, y_mm=c.y_mm,
                  exposure_start_sec=c.exposure_start.sec, exposure_start_nanosec=c.exposure_start.nanosec,
                  exposure_s=c.exposure_s, mode=2, snr=c.snr, flux_e=c.flux_e)
    _assert_view(cdr.centroid(serialize_message(c)), fields)
    back = deserialize_message(cdr.CentroidEncoder(frame_id).pack(*fields.values()), M.Centroid)
    assert back.header.frame_id == frame_id
    _assert_view(cdr.centroid(serialize_message(back)), fields)
    with pytest.raises(cdr.CdrError):
        cdr.centroid(serialize_message(c)[:-1])

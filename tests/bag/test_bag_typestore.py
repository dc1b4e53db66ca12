"""fgs_nodes.bag.typestore: one shared typestore with every fgs_msgs type; a bag's own definitions
decode in a separate store and never leak into the shared one; the raw-CDR stamp; the bag layer
imports neither ROS nor the evaluation."""
import struct
import subprocess
import sys

import pytest

from bag_samples import plain_bag
from fgs_nodes import bag as B

WIND = 'balloon_msgs/msg/Wind'
WIND_DEF = 'float64 speed_m_s\nstring label\n'


def test_shared_typestore_has_every_fgs_type():
    ts = B.typestore()
    assert B.typestore() is ts
    assert {f'fgs_msgs/msg/{n}' for n in B.MSG_NAMES} <= set(ts.fielddefs)
    assert {p.stem for p in B.msg_dir().glob('*.msg')} == set(B.MSG_NAMES)


@pytest.fixture
def wind_bag(tmp_path):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg(WIND_DEF, WIND))
    Wind = ts.types[WIND]
    return plain_bag(tmp_path / 'bag', [('/wind', WIND, 10 + i, Wind(speed_m_s=1.5 * i, label=f'w{i}'))
                                        for i in range(4)], typestore=ts)


def test_decoder_adds_the_bags_types_in_a_separate_store(wind_bag):
    shared = B.typestore()
    before = set(shared.fielddefs)
    bag = B.open_bag(wind_bag)
    assert 'speed_m_s' in bag.topics['/wind'].msgdef
    dec = B.decoder(bag)
    assert dec is not shared
    got = [dec.deserialize_cdr(raw, WIND) for _, _, raw in bag.messages]
    assert [(w.speed_m_s, w.label) for w in got] == [(1.5 * i, f'w{i}') for i in range(4)]
    assert set(shared.fielddefs) == before and WIND not in shared.fielddefs
    assert 'fgs_msgs/msg/Centroid' in dec.fielddefs          # the separate store still knows ours
    assert [m.label for m in B.read_messages(wind_bag)['/wind']] == [f'w{i}' for i in range(4)]
    assert WIND not in B.typestore().fielddefs


def test_decoder_of_known_types_is_the_shared_store(tmp_path):
    String = B.typestore().types['std_msgs/msg/String']
    bag = B.open_bag(plain_bag(tmp_path / 'bag', [('/s', 'std_msgs/msg/String', 1, String(data='x'))]))
    assert B.decoder(bag) is B.typestore()


def test_a_bad_definition_is_an_error():
    with pytest.raises(ValueError, match='cannot parse the definition of bad_msgs/msg/X'):
        B.with_definitions([('bad_msgs/msg/X', 'float64 [[[ nope', 'msg')])
    info = B.TopicInfo('/x', 'bad_msgs/msg/X', 'float64 [[[ nope', 'msg', 1)
    with pytest.raises(B.BagError, match='bad_msgs/msg/X'):
        B.decoder({'/x': info})


@pytest.mark.parametrize('sec, nanosec', [(0, 0), (1, 999_999_999), (1_700_000_000, 123_456_789), (-2, 5)])
@pytest.mark.parametrize('endian, flag', [('<', 1), ('>', 0)])
def test_raw_stamp(sec, nanosec, endian, flag):
    raw = bytes([0, flag, 0, 0]) + struct.pack(endian + 'iI', sec, nanosec) + b'rest'
    assert B.stamp_ns(raw) == sec * 1_000_000_000 + nanosec


def test_raw_stamp_of_a_short_message_is_zero():
    assert B.stamp_ns(b'\x00\x01\x00\x00\x01') == 0


def test_the_bag_layer_imports_no_ros_and_no_evaluation():
    code = ('import sys, fgs_nodes.bag; bad = [m for m in ("rclpy", "fgs_msgs", "fgs_nodes.evaluate") '
            'if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_a_bag_recorded_with_an_older_fgs_definition_decodes_with_its_own(tmp_path):
    """Centroid before the guider's fields (mode, snr, flux_e; issue 16): the bag's own definition decodes
    it, the shared store is untouched, and read_bag gives those frames TRACK with no SNR."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    ours = (B.msg_dir() / 'Centroid.msg').read_text()
    old_def = ours[:ours.index('uint8 MODE_TRACK')] + ours[ours.index('uint8 camera_id'):ours.index('uint8 mode ')]
    assert 'flux_e' not in old_def and 'exposure_s' in old_def
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg(old_def, 'fgs_msgs/msg/Centroid'))
    C, Time = ts.types['fgs_msgs/msg/Centroid'], ts.types['builtin_interfaces/msg/Time']
    Header = ts.types['std_msgs/msg/Header']
    msgs = [('/fgs/fsc1/centroid', 'fgs_msgs/msg/Centroid', 10_000_000 * i,
             C(header=Header(stamp=Time(sec=0, nanosec=10_000_000 * i), frame_id='fsc1'), camera_id=1, role=2,
               frame_seq=i, valid=True, x_px=0.5 * i, y_px=-0.25 * i, x_mm=0.1 * i, y_mm=0.2, exposure_start=
               Time(sec=0, nanosec=10_000_000 * i), exposure_s=0.0)) for i in range(3)]
    path = plain_bag(tmp_path / 'old', msgs, typestore=ts)
    before = dict(B.typestore().fielddefs)
    dec = B.decoder(B.open_bag(path))
    assert dec is not B.typestore() and dict(B.typestore().fielddefs) == before
    got = [m for m in B.read_messages(path)['/fgs/fsc1/centroid']]
    assert [(m.frame_seq, m.x_px) for m in got] == [(i, 0.5 * i) for i in range(3)]
    from fgs_nodes.bag import read_bag
    rec = read_bag(path).cameras['fsc1']
    assert list(rec.x_px) == [0.0, 0.5, 1.0] and (rec.mode == 0).all() and (rec.snr == 0).all()


@pytest.mark.parametrize('frame_id,node_name,step,frames', [
    ('', 'fsc1', 0, 0), ('', 'fsc2', 2999, 57), ('x', 'rsc', 2 ** 40 + 3, 2 ** 32 - 1),
    ('fsc1', 'a_camera_with_a_long_name', 12345, 7), ('abc', 'ab', 1, 1), ('abcdefg', 'abcdefgh', 99, 3),
])
def test_step_ack_fields_read_in_place_and_restamped_equal_the_serialized_message(frame_id, node_name, step, frames):
    """Every alignment of the two strings before the uint64 step; rosbags' serializer is the reference."""
    ts = B.typestore()
    StepAck, Header, Time = (ts.types[t] for t in ('fgs_msgs/msg/StepAck', 'std_msgs/msg/Header',
                                                   'builtin_interfaces/msg/Time'))
    msg = StepAck(header=Header(stamp=Time(sec=3, nanosec=5), frame_id=frame_id), node_name=node_name, step=step,
                  frames_published=frames)
    raw = bytes(ts.serialize_cdr(msg, 'fgs_msgs/msg/StepAck'))
    v = B.step_ack_fields(raw)
    assert (v.node_name, v.step, v.frames_published) == (node_name, step, frames)
    with pytest.raises(ValueError, match='StepAck of'):
        B.step_ack_fields(raw[:-4])
    # re-stamped for another step: the bytes the serializer gives that ack
    other = StepAck(header=Header(stamp=Time(sec=17, nanosec=990_000_000), frame_id=frame_id), node_name=node_name,
                    step=step + 12, frames_published=frames)
    assert B.step_ack_restamped(raw, v, step + 12, 17_990_000_000) == bytes(ts.serialize_cdr(other,
                                                                                           'fgs_msgs/msg/StepAck'))

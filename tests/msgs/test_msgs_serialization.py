"""Every fgs_msgs message imports, round-trips through rclpy.serialization and
serializes to exactly the same CDR bytes as rosbags (the recorder's library)."""
import numpy as np
import pytest

import msg_samples

EXPECTED = {'Attitude', 'Centroid', 'Estimate', 'FsmCommand', 'FsmState',
            'PlantTruth', 'RollCommand', 'RollState', 'StepAck'}
NAMES = msg_samples.msg_names()


def test_all_expected_messages_present():
    assert EXPECTED <= set(NAMES), f'missing .msg files: {EXPECTED - set(NAMES)}'


@pytest.fixture(scope='module')
def typestore():
    return msg_samples.make_typestore()


@pytest.mark.parametrize('name', NAMES)
def test_import_and_sample_is_non_trivial(name):
    cls = msg_samples.msg_class(name)
    msg = msg_samples.sample(name)
    assert msg != cls(), 'sample equals the default message; the filler did nothing'
    fields = msg.get_fields_and_field_types()
    assert fields.get('header') == 'std_msgs/Header', f'{name} must carry a std_msgs/Header'
    assert msg.header.frame_id and msg.header.stamp.sec > 0


@pytest.mark.parametrize('name', NAMES)
def test_rclpy_roundtrip(name):
    from rclpy.serialization import deserialize_message, serialize_message

    cls = msg_samples.msg_class(name)
    msg = msg_samples.sample(name)
    data = serialize_message(msg)
    back = deserialize_message(data, cls)
    assert back == msg
    # a different sample must give different bytes (the comparison has teeth)
    assert serialize_message(msg_samples.sample(name, seed=5)) != data


@pytest.mark.parametrize('name', NAMES)
def test_same_bytes_as_rosbags_cdr(name, typestore):
    from rclpy.serialization import deserialize_message, serialize_message

    cls = msg_samples.msg_class(name)
    msg = msg_samples.sample(name)
    typename = msg_samples.rosbags_typename(msg)
    rb_msg = msg_samples.to_rosbags(typestore, msg)

    rclpy_bytes = bytes(serialize_message(msg))
    rosbags_bytes = bytes(typestore.serialize_cdr(rb_msg, typename))
    # Same bytes -- except alignment padding: Fast CDR leaves padding bytes
    # uninitialised (arbitrary memory), rosbags writes zeros. The padding
    # offsets come from an independent walk of the CDR layout.
    padding, expected_len = msg_samples.cdr_padding_mask(msg)
    assert len(rclpy_bytes) == len(rosbags_bytes) == expected_len, (
        f'{typename}: rclpy {len(rclpy_bytes)} B, rosbags {len(rosbags_bytes)} B, '
        f'layout walk {expected_len} B')
    assert rclpy_bytes[:4] == rosbags_bytes[:4] == b'\x00\x01\x00\x00'  # CDR_LE
    diff = [i for i in range(len(rclpy_bytes))
            if i not in padding and rclpy_bytes[i] != rosbags_bytes[i]]
    assert not diff, f'{typename}: data bytes differ at offsets {diff[:20]}'
    assert all(rosbags_bytes[i] == 0 for i in padding)
    assert len(padding) < len(rclpy_bytes) // 4, 'padding mask implausibly large'

    # and across: rosbags bytes -> rclpy message, rclpy bytes -> rosbags message
    assert deserialize_message(rosbags_bytes, cls) == msg
    rb_back = typestore.deserialize_cdr(rclpy_bytes, typename)
    for field in msg.get_fields_and_field_types():
        got, want = getattr(rb_back, field), getattr(rb_msg, field)
        if isinstance(want, np.ndarray):
            np.testing.assert_array_equal(got, want)
        elif field == 'header':
            assert (got.stamp.sec, got.stamp.nanosec, got.frame_id) == \
                (want.stamp.sec, want.stamp.nanosec, want.frame_id)
        elif hasattr(want, '__dataclass_fields__'):
            assert got == want
        else:
            assert got == want, field

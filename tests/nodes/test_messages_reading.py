"""nodes.messages.reading: a raw subscription's bytes read in place; bytes the reader refuses are counted, not raised."""
import pytest
from rclpy.serialization import serialize_message

from fgs_msgs import msg as M
from fgs_nodes import bag as B
from fgs_nodes import cdr
from fgs_nodes.core.gate import REASONS
from fgs_nodes.nodes.messages import reading


def _raw(msg):
    msg.header.frame_id = 'focal_plane'
    return serialize_message(msg)


@pytest.mark.parametrize('read,msg', [(cdr.attitude, M.Attitude(step=7)), (cdr.fsm_state, M.FsmState(step=7)),
                                      (cdr.estimate, M.Estimate(step=7)), (cdr.plant_truth, M.PlantTruth(step=7)),
                                      (B.step_ack_fields, M.StepAck(step=7))])
def test_a_good_message_reaches_the_callback_and_a_truncated_one_is_counted_as_malformed(read, msg):
    got, rejected = [], []
    cb = reading(read, got.append, lambda reason, detail: rejected.append((reason, detail)))
    raw = _raw(msg)
    cb(raw)
    assert [v.step for v in got] == [7] and rejected == []
    for n in (0, 10, 20):   # inside the fields every reader reads (header, step)
        cb(raw[:n])
    assert len(got) == 1
    assert [r for r, _ in rejected] == ['malformed'] * 3 and 'malformed' in REASONS
    assert rejected[0][1].startswith('0 bytes: ')


def _block(topic, steps):
    return cdr.StepBlockEncoder(topic).pack([_raw(M.FsmState(step=k)) for k in steps])


def test_a_block_gives_the_callback_each_carried_message_in_order_and_a_bad_block_is_counted_as_malformed():
    from fgs_nodes.blocks import block_reading
    got, rejected = [], []
    cb = block_reading(reading(cdr.fsm_state, got.append, None), lambda r, d: rejected.append((r, d)),
                       '/fgs/fsm/state')
    cb(_block('/fgs/fsm/state', [5, 6, 7]))
    assert [v.step for v in got] == [5, 6, 7] and rejected == []
    raw = _block('/fgs/fsm/state', [8])
    for bad in (raw[:20], _block('/fgs/plant/truth', [8])):   # cut short; another topic's block
        cb(bad)
    assert [v.step for v in got] == [5, 6, 7]
    assert [r for r, _ in rejected] == ['malformed'] * 2 and 'another' not in rejected[0][1]
    assert "a block of '/fgs/plant/truth' on /fgs/fsm/state" in rejected[1][1]

"""core.gate: what a received centroid must satisfy (one table of bad frames, each with its reason),
sequence re-synchronisation, and the counts' round trip through diagnostics key/value pairs."""
import math

import pytest

from fgs_nodes.core import gate

P = gate.GateParams(camera_id=2, half_width_px=970.0, half_height_px=730.0, pixel_mm=0.00454,
                    future_tolerance_s=0.5, max_frame_gap=100)
NOW = 100.0
LAST = gate.GateState(last_seq=40, last_stamp_s=99.0)
GOOD = dict(camera_id=2, frame_seq=41, valid=True, x_px=1.0, y_px=-2.0, x_mm=0.00454, y_mm=-0.00908,
            stamp_s=99.05)


def check(state=LAST, earliest_s=0.0, **change):
    return gate.check_centroid(P, state, **{**GOOD, **change}, now_s=NOW, earliest_s=earliest_s)


@pytest.mark.parametrize("change,reason", [
    ({}, None),
    ({"x_mm": math.nan}, "non_finite"),
    ({"y_px": -math.inf}, "non_finite"),
    ({"stamp_s": math.nan}, "non_finite"),
    ({"x_mm": math.nan, "valid": False}, None),          # a frame without a star may carry anything
    ({"x_px": 971.0, "x_mm": 971 * 0.00454}, "off_detector"),
    ({"y_px": -731.0}, "off_detector"),
    ({"x_mm": 1e6}, "off_detector"),                      # px fine, mm not: the mm field is what is used
    ({"x_px": 2000.0, "valid": False}, None),
    ({"camera_id": 1}, "wrong_camera"),
    ({"camera_id": 1, "x_mm": math.nan}, "wrong_camera"),  # the first failed check names it
    ({"stamp_s": NOW + 0.5}, None),                       # within the tolerance
    ({"stamp_s": NOW + 0.51}, "future_stamp"),
    ({"stamp_s": 98.9}, "stamp_backwards"),              # before the last accepted frame
    ({"stamp_s": -1.0}, "stamp_backwards"),              # before the run
    ({"frame_seq": 40}, "seq_repeat"),
    ({"frame_seq": 3}, "seq_repeat"),
    ({"frame_seq": 140}, None),                           # a gap of max_frame_gap: frames lost on the way
    ({"frame_seq": 141}, "seq_jump"),
    ({"frame_seq": 2 ** 32 - 1}, "seq_jump"),
])
def test_one_centroid(change, reason):
    got, new = check(**change)
    assert got == reason
    if reason is None:
        msg = GOOD | change
        assert (new.last_seq, new.last_stamp_s) == (msg["frame_seq"], msg["stamp_s"])
    else:
        assert (new.last_seq, new.last_stamp_s) == (LAST.last_seq, LAST.last_stamp_s)  # nothing accepted


def test_the_first_frame_may_start_anywhere_below_the_gap():
    assert check(gate.GateState(), frame_seq=0)[0] is None
    assert check(gate.GateState(), frame_seq=99)[0] is None
    assert check(gate.GateState(), frame_seq=100)[0] == "seq_jump"


def test_one_huge_frame_seq_does_not_lock_out_the_real_camera():
    """The bug of issue 10: one frame with frame_seq 2^31 made the estimator ignore every later real frame."""
    st = LAST
    reason, st = check(st, frame_seq=2 ** 31)
    assert reason == "seq_jump"
    for seq in range(41, 60):
        reason, st = check(st, frame_seq=seq, stamp_s=99.0 + 0.05 * (seq - 40))
        assert reason is None, seq
    assert st.last_seq == 59


def test_a_restarted_camera_is_taken_back_after_three_consecutive_frames():
    st = LAST
    out = []
    for seq in range(0, 5):
        reason, st = check(st, frame_seq=seq, stamp_s=99.1 + 0.05 * seq)
        out.append(reason)
    assert out == ["seq_repeat", "seq_repeat", None, None, None]
    assert st.last_seq == 4


def test_scattered_bad_sequence_numbers_never_resynchronise():
    st = LAST
    for i in range(20):
        reason, st = check(st, frame_seq=10 ** 9 + 10 * i)
        assert reason == "seq_jump"
    assert st.last_seq == 40


def test_counts_round_trip_through_key_value_pairs():
    r = gate.Rejections()
    for topic, reason in [("/fgs/fsc2/centroid", "non_finite"), ("/fgs/fsc2/centroid", "non_finite"),
                          ("/fgs/fsc1/centroid", "seq_jump"), ("/fgs/estimator/estimate", "malformed")]:
        r.reject(topic, reason)
    assert r.total == 4
    pairs = r.key_values() + [("something else", "3"), ("rejected non_finite /x", "not a number")]
    assert gate.parse_counts(pairs) == {"/fgs/estimator/estimate": {"malformed": 1},
                                        "/fgs/fsc1/centroid": {"seq_jump": 1},
                                        "/fgs/fsc2/centroid": {"non_finite": 2}}
    with pytest.raises(ValueError, match="unknown reason"):
        r.reject("/x", "bad")

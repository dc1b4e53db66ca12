"""``fgs_nodes.trace``: the event traces of a run read back, and a lockstep frame's critical path split into its
segments (built here from a synthetic trace whose every segment is known)."""
import pytest
from numpy.testing import assert_allclose

from fgs_nodes import topics as T
from fgs_nodes.trace import CHAIN_SEGMENTS, Tracer, frame_chain, read_traces

SEG_US = [11, 22, 33, 44, 55, 66, 77, 88, 99, 110, 121, 132, 143]   # one duration per CHAIN_SEGMENTS entry [us]


def _frames(n_frames, *, framing=('fsc2', 'fsc1'), t0_ns=1_000_000, idle_us=0, overlap_us=0):
    """Traces of ``n_frames`` lockstep frames, each crossing the loop with the durations SEG_US (plus, in the
    other camera, a callback on each truth block that publishes nothing: it did not frame). With ``overlap_us``,
    every publish call returns that long after its receiver started (what is left of it runs beside)."""
    tr = {n: [] for n in ('estimator', 'fsm_controller', 'optics_plant', 'fsc1', 'fsc2')}
    est_b, st_b, tr_b = (T.block_topic(t) for t in (T.ESTIMATE, T.FSM_STATE, T.CAMERA_TRUTH))
    late = overlap_us * 1000
    t = t0_ns
    for i in range(n_frames + 1):
        cam = framing[i % len(framing)]
        other = [c for c in ('fsc1', 'fsc2') if c != cam][0]
        marks = [t]
        for d in SEG_US:
            marks.append(marks[-1] + d * 1000)
        e0, e1, c0, cs0, cs1, p0, pt0, pt1, f0, fc0, fc1, fa1, ack, e0n = marks
        tr['estimator'] += [(e0, 'pub0', T.ESTIMATE), (c0 + late if late else e1, 'pub1', T.ESTIMATE)]
        if i == n_frames:
            break
        tr['fsm_controller'] += [(c0, 'cb0', est_b), (cs0, 'pub0', T.FSM_STATE),
                                 (p0 + late if late else cs1, 'pub1', T.FSM_STATE), (p0 + late + 1, 'cb1', est_b)]
        tr['optics_plant'] += [(p0, 'cb0', st_b), (pt0, 'pub0', T.CAMERA_TRUTH),
                               (f0 + late if late else pt1, 'pub1', T.CAMERA_TRUTH), (f0 + late + 1, 'cb1', st_b)]
        tr[cam] += [(f0, 'cb0', tr_b), (fc0, 'pub0', T.centroid_topic(cam)), (fc1, 'pub1', T.centroid_topic(cam)),
                    (fa1 - 1000, 'pub0', T.LOCKSTEP_ACK), (ack + late if late else fa1, 'pub1', T.LOCKSTEP_ACK),
                    (ack + late + 1, 'cb1', tr_b)]
        tr[other] += [(f0 + 500, 'cb0', tr_b), (f0 + 900, 'cb1', tr_b)]
        tr['estimator'] += [(ack, 'cb0', T.LOCKSTEP_ACK), (e0n + 1, 'cb1', T.LOCKSTEP_ACK)]
        t = e0n + idle_us * 1000
    return {n: sorted(ev) for n, ev in tr.items()}


@pytest.mark.parametrize('framing, overlap_us', [(('fsc2',), 0), (('fsc2', 'fsc1'), 0), (('fsc1', 'fsc2', 'fsc2'), 0),
                                                 (('fsc2', 'fsc1'), 40)])
def test_frame_chain_recovers_every_segment_of_every_frame(framing, overlap_us):
    """Every segment as built; when each publish call returns after its receiver started (``overlap_us``), the
    publish ends on the path where the receiver starts: its hop is 0 (never negative) and the publish holds it."""
    got = frame_chain(_frames(20, framing=framing, overlap_us=overlap_us), ['fsc1', 'fsc2'], skip=0.0)
    assert len(got['frame']) == 20
    want = dict(zip((name for name, _ in CHAIN_SEGMENTS), SEG_US))
    if overlap_us:
        for pub, hop in (('estimator publish', 'hop estimator -> controller'),
                         ('controller publish', 'hop controller -> plant'), ('plant publish', 'hop plant -> camera'),
                         ('camera ack', 'hop camera -> estimator')):
            want[pub], want[hop] = want[pub] + want[hop], 0
    for name, us in want.items():
        assert_allclose(got[name], us, rtol=0, atol=1e-9, err_msg=name)
    assert_allclose(got['frame'], sum(SEG_US), rtol=0, atol=1e-9)


def test_frame_chain_puts_a_wait_where_it_is_and_the_segments_add_up_to_the_frame():
    # time between the estimator's compute and its next publish (idle, waiting for a CPU) lands in the estimator's
    # compute, the last segment; every frame is still the sum of its segments
    got = frame_chain(_frames(10, idle_us=500), ['fsc1', 'fsc2'], skip=0.0)
    assert len(got['frame']) == 10
    assert_allclose(got['estimator compute'], SEG_US[-1] + 500, rtol=0, atol=1e-9)
    for i in range(10):
        assert sum(got[name][i] for name, _ in CHAIN_SEGMENTS) == pytest.approx(got['frame'][i], abs=1e-9)


def test_frame_chain_skips_the_start_and_the_end_and_a_path_it_cannot_follow():
    tr = _frames(20)
    assert len(frame_chain(tr, ['fsc1', 'fsc2'], skip=0.25)['frame']) == 10
    no_cams = frame_chain({n: ev for n, ev in tr.items() if not n.startswith('fsc')}, ['fsc1', 'fsc2'], skip=0.0)
    assert no_cams['frame'] == [] and all(v == [] for v in no_cams.values())


def test_traces_are_written_and_read_back_in_time_order(tmp_path):
    t = Tracer(tmp_path / 'x' / 'fsc1.trace')
    t('pub0', '/fgs/fsc1/centroid')
    t('pub1', '/fgs/fsc1/centroid')
    t.close()
    got = read_traces(tmp_path / 'x')
    assert list(got) == ['fsc1'] and [e for _t, e, _tp in got['fsc1']] == ['pub0', 'pub1']
    assert got['fsc1'][0][0] <= got['fsc1'][1][0]


def test_a_malformed_trace_line_names_its_file_and_line(tmp_path):
    (tmp_path / 'plant.trace').write_text('12 cb0 /fgs/fsm/state/block\nnot a line\n')
    with pytest.raises(ValueError, match=r'plant\.trace:2: expected'):
        read_traces(tmp_path)


def test_a_trace_folder_that_cannot_be_made_is_a_clear_error(tmp_path):
    from fgs_nodes.trace import TRACE_ENV, check_dir
    (tmp_path / 'file').write_text('')
    with pytest.raises(ValueError, match=rf"{TRACE_ENV}=.*file/x: cannot create or write the trace folder "
                                         r"\(Not a directory\)"):
        check_dir(tmp_path / 'file' / 'x')
    check_dir(tmp_path / 'new' / 'dir')   # made, with its parents
    assert (tmp_path / 'new' / 'dir').is_dir()

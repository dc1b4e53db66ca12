"""The node graph in lockstep with the photometric camera model and the guider (issue 16): every recorded
centroid (its guiding mode, SNR and flux included), estimate and FSM command of ``superbit_multi_guiding``
(photometric cameras with readout and processing latency, guiding modes, a satellite trail and a cloud)
equals the reference engine's (<= 1e-12 abs, SI units), and each camera node says at start-up what its
budget gives. One short run that covers acquisition, a trail, a loss under the cloud and reacquisition."""
import numpy as np

from conftest import REPO_ROOT
from engine_compare import assert_bag_equals_engine, assert_one_ack_per_step, graph_run

from fgs_nodes import bag as B
from fgs_nodes.core import camera as cam
from fgs_nodes.core import guiding as G
from fgs_nodes.core.model import camera_params

DURATION_S = 10.0


def test_lockstep_photometric_with_guiding_modes_equals_reference_engine(tmp_path):
    s = graph_run(f'{REPO_ROOT}/scenarios/superbit_multi_guiding.yaml', tmp_path / 'run', duration_s=DURATION_S,
                  timeout_s=100)
    sc = B.bag_scenario(s.bag_path)
    assert sc.duration_s == DURATION_S and all(sc.nodes[c]['noise_model'] == 'photometric' for c in sc.cameras)
    a, ref = assert_bag_equals_engine(s.bag_path, tol=1e-12, steps=1000)
    assert_one_ack_per_step(s.bag_path)   # with a latency, counts change at steps without truth, inside runs
    for name, rec in a.cameras.items():
        assert len(rec.valid) > 50 and set(rec.mode) == set(G.MODE_CODES.values()), name   # all three modes
        assert np.isfinite(rec.snr).all() and (rec.snr != 0).all()
    assert not ref.estimate_valid.all() and ref.estimate_valid.mean() > 0.5     # the cloud opened the loop
    for c in camera_params(sc):
        log = (s.run_dir / 'logs' / f'{c.name}.log').read_text()
        assert cam.describe_noise(c) in log, c.name      # 'photometric noise 0.008699 px (6432 e-, SNR 76.19, ...'
        assert f'latency {c.latency_s * 1e3:.3g} ms, guiding modes' in log, c.name

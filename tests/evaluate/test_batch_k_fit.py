"""fgs batch's exposures (drawn, recorded as a bag, analysed like flight data) against the closed-form k_fit
(core.coupling), in the literal and in the flight-consistent calibration."""
import os

import numpy as np
import pytest

from fgs_nodes.core.coupling import predict_k_fit
from fgs_nodes.core.scenario import load_scenario
from fgs_nodes.evaluate import batch

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along

SCEN = os.path.join(os.path.dirname(__file__), "..", "..", "scenarios")
DRAW = dict(duration_s=60.0, roll_amplitude_arcsec=(0.5, 2.0), roll_frequency_hz=(0.4, 0.6),
            slow_amplitude_arcsec=(2.0, 6.0))   # fgs batch's defaults


def test_batch_exposure_k_fit_is_the_closed_form(tmp_path):
    """Exposure 0 of ``fgs batch --seed 1 --scenario scenarios/flight/superbit_single_rsc_flight.yaml``: its row's
    k_fit (from the bag, whose scenario carries the calibration block) is the closed form's within 3 standard
    errors of the fit (tests/core/test_core_coupling.py: every loop state on engine exposures)."""
    base = load_scenario(os.path.join(SCEN, "flight", "superbit_single_rsc_flight.yaml"))
    sc, drawn = batch.draw_scenario(base, np.random.default_rng(1), 0, seed=1, **DRAW)
    assert sc.calibration == base.calibration and sc.nodes["optics_plant"]["empirical_gain"] < 30
    (row,) = batch.run_exposure((0, sc.to_yaml(), drawn, str(tmp_path / sc.name), False))
    p = predict_k_fit(sc)[row["passive"]]
    assert abs(row["k_fit"] - p.k_fit) <= 3 * row["k_fit_stderr"], (row["k_fit"], p.k_fit, row["k_fit_stderr"])

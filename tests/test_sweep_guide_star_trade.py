"""``fgs sweep --preset guide-star-trade`` (issue 16): guide-star magnitude against update rate for SuperBIT's
and GigaBIT's apertures on the photometric cameras; the faintest usable star read off the table."""
import json
import math
import subprocess
import sys

import pytest

from conftest import REPO_ROOT

from fgs_nodes import sweep as S
from fgs_nodes.core.model import camera_params
from fgs_nodes.core.photometry import readout_time_s
from fgs_nodes.core.scenario import from_document
from fgs_nodes.core.scenario import parse_yaml

pytestmark = pytest.mark.background   # CPU only: make test runs it at idle CPU priority all along


def _cams(p):
    return {c.name: c for c in camera_params(from_document(parse_yaml(p.scenario_yaml)))}


def test_the_preset_plans_every_rate_and_magnitude_for_both_apertures():
    points = S.guide_star_trade(n=3, modes=("multi",), duration_s=5.0)
    assert len(points) == 2 * 4 * 3                                     # apertures x rates x magnitudes
    seen = set()
    for p in points:
        cams = _cams(p)
        d = cams["fsc2"].aperture_diameter_m
        assert d in (0.5, 1.2) and cams["fsc1"].aperture_diameter_m == d
        for c in cams.values():
            t_read = readout_time_s(c.roi_width_px, c.roi_height_px, c.pixel_rate_px_per_s, c.readout_overhead_s)
            # synchronous at f, exposure = 1/f - t_read: the ROI's maximum frame rate is exactly f
            assert c.rate_sigma_hz == 0.0 and c.exposure_s == pytest.approx(1 / c.rate_hz - t_read, rel=1e-15)
            assert c.budget.max_frame_rate_hz == pytest.approx(c.rate_hz, rel=1e-12)
            assert c.guide_star_mag == cams["fsc2"].guide_star_mag
        seen.add((d, cams["fsc2"].rate_hz, cams["fsc2"].guide_star_mag))
        assert set(p.params) >= set(S.TRADE_AXES)
    assert seen == {(d, f, m) for d in (0.5, 1.2) for f in S.TRADE_RATES_HZ for m in (8.0, 13.0, 18.0)}


def test_the_faintest_usable_star_is_read_off_the_table():
    """Fake σ̄_sci (0.5", growing past V 14 as 0.5 + 0.1 (V - 14)^2) on the planned points: by σ̄_sci the faintest
    star is the last one within 10 % of the best (0.55"), unsaturated, counted from the brightest unsaturated; the
    faintest usable also needs an SNR of at least 10 at both cameras (the budgets' own)."""
    points = S.guide_star_trade(n=11, rates_hz=(20.0,), modes=("multi",), duration_s=5.0)
    rows = []
    for p in points:
        v = _cams(p)["fsc2"].guide_star_mag
        rows.append({"scenario_yaml": p.scenario_yaml, "mode": p.mode, "seed": p.seed,
                     "sigma_sci_arcsec": 0.5 + (0.1 * (v - 14) ** 2 if v > 14 else 0.0)})
    table = {c["aperture_diameter_m"]: c for c in S.trade_table(rows)}
    for d in (0.5, 1.2):
        c = table[d]
        assert c["rate_hz"] == 20.0 and [p["mag"] for p in c["points"]] == [float(m) for m in range(8, 19)]
        # V 14: 0.5; V 15: 0.6 > 1.1 x 0.5: by sigma_sci the faintest is 14
        u = c["usable"]["multi"]
        assert u["best_sigma_sci_arcsec"] == 0.5 and u["faintest_by_sigma_sci_mag"] == 14.0
        snr_ok = [p["mag"] for p in c["points"] if p["min_snr"] >= 10 and not p["saturated"]]
        assert u["faintest_usable_mag"] == min(14.0, max(snr_ok))
        fsc2 = [p["cameras"]["fsc2"] for p in c["points"]]
        # fainter: fewer electrons, more noise, lower SNR; the budget is the scenario's (V 18 is 10^4 x fainter than V 8)
        assert all(a["centroid_sigma_px"] < b["centroid_sigma_px"] and a["snr"] > b["snr"] for a, b in zip(fsc2, fsc2[1:]))
        assert fsc2[0]["star_e"] == pytest.approx(1e4 * fsc2[-1]["star_e"], rel=1e-12)
        # latency: FSC2's ROI readout (64 x 64 px at 5e7 px/s (SuperBIT) or 1e9 px/s (GigaBIT) + 1 ms), one 10 ms
        # step to publication; the age of the exposure's middle when the loop gets it: exposure / 2 + 10 ms
        for q in fsc2:
            assert q["latency_s"] == pytest.approx(readout_time_s(64, 64, {0.5: 5e7, 1.2: 1e9}[d], 0.001), rel=1e-12)
            assert q["delay_s"] == pytest.approx(0.01, abs=1e-15)
            assert q["age_at_publication_s"] == pytest.approx(q["exposure_s"] / 2 + 0.01, rel=1e-12)
    # GigaBIT's 1.2 m saturates at the bright end at 20 Hz (exposure 0.049 s), SuperBIT's 0.5 m not at V 10 ...
    assert table[1.2]["points"][0]["saturated"] and not table[0.5]["points"][2]["saturated"]
    # ... so its curve starts at the brightest unsaturated star
    first = next(p["mag"] for p in table[1.2]["points"] if not p["saturated"])
    assert 9.0 <= first <= 12.0 and table[1.2]["usable"]["multi"]["faintest_usable_mag"] == 14.0
    # at 20 Hz SuperBIT's FSC2 falls below SNR 10 past V 13 (17.6 at V 13, 9.0 at V 14: trade.json of the README run)
    assert table[0.5]["usable"]["multi"]["faintest_usable_mag"] == 13.0


def test_fgs_sweep_guide_star_trade_preset(tmp_path):
    out = tmp_path / 'gst'
    r = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'sweep', '--preset', 'guide-star-trade', '--points', '2',
                        '--modes', 'multi', '--seeds', '1', '--duration-s', '5', '--workers', '1', '--out', str(out)],
                       capture_output=True, text=True, timeout=1700, cwd=REPO_ROOT)
    assert r.returncode == 0, r.stderr
    assert 'sweep: 16 points in ' in r.stderr and '(0 on the scalar engine)' in r.stderr, r.stderr   # batched
    assert 'sweep batches: ' in r.stderr and '(100 %)' in r.stderr
    trade = json.loads((out / 'trade.json').read_text())
    assert trade['margin'] == S.TRADE_USABLE_MARGIN and trade['min_snr'] == S.TRADE_MIN_SNR
    assert len(trade['curves']) == 8
    for c in trade['curves']:
        assert [p['mag'] for p in c['points']] == [8.0, 18.0]
        assert all(math.isfinite(p['sigma_sci_arcsec']['multi']) for p in c['points'])
    assert (out / 'trade.png').is_file() and (out / 'sweep.png').is_file()
    r2 = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'sweep', '--preset', 'guide-star-trade', 'x.yaml',
                         '--out', str(out)], capture_output=True, text=True, timeout=1700, cwd=REPO_ROOT)
    assert r2.returncode == 2 and 'sets the base scenarios and the axes itself' in r2.stderr

"""Write docs/foxglove-layout.json: the Foxglove layout of a run, live (``fgs run --foxglove``) or from its bag.

    python tools/foxglove_layout.py [--out docs/foxglove-layout.json]

Every plot reads a topic both the bridge serves and the bag holds (the same names, the same ROS 2 schemas), at the
message's log time (the header stamp: simulated time in lockstep). σ of the science field is computed in the
layout itself by a Foxglove user script from /fgs/plant/truth (the science stars' displacements) and /fgs/scenario
(the plate scale): the running σ̄_sci over the last WINDOW_S, the mean over the science stars of
sqrt(σx² + σy²), as ``fgs evaluate`` computes it over a whole run (``core.metrics.sigma_sci``). The cameras are
SuperBIT's (fsc1, fsc2); tests/graph/test_graph_foxglove.py checks that the layout names only channels and fields
the bridge advertises.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'fgs_nodes'))

from fgs_nodes import topics as T  # noqa: E402

WINDOW_S = 10.0   # [s] the running σ̄_sci's window
SCRIPT_OUTPUT = '/studio_script/fgs_science_field'
CAMERAS = ('fsc1', 'fsc2')

SCRIPT = '''// sigma of the science field: the running mean over the science stars of sqrt(sx^2 + sy^2) [arcsec] over the last
// WINDOW_S seconds (fgs evaluate's sigma_sci over the whole run), from the plant truth's science-star displacements;
// the plate scale is read from the run's scenario (optics_plant.plate_scale_arcsec_per_um).
import { Input } from "./types";

export const inputs = ["@TRUTH@", "@SCENARIO@"];
export const output = "@OUTPUT@";

const WINDOW_S = @WINDOW_S@;

type Output = {
  sigma_sci_arcsec: number;   // NaN until the scenario (plate scale) has been seen
  sigma_sci_um: number;
  window_s: number;
  samples: number;
  stars: number;
};

let arcsecPerMm = NaN;
let times: number[] = [];
let xs: number[][] = [];
let ys: number[][] = [];
let sum: number[] = [];
let sumSq: number[] = [];
let head = 0;
let lastT = -Infinity;

function reset(stars: number): void {
  times = []; xs = []; ys = []; head = 0;
  sum = new Array(2 * stars).fill(0);
  sumSq = new Array(2 * stars).fill(0);
}

export default function script(event: Input<"@TRUTH@"> | Input<"@SCENARIO@">): Output | undefined {
  if (event.topic === "@SCENARIO@") {
    const m = /plate_scale_arcsec_per_um:\\s*([-+0-9.eE]+)/.exec((event.message as any).data as string);
    if (m) {
      arcsecPerMm = parseFloat(m[1]) * 1e3;
    }
    return undefined;
  }
  const msg = event.message as any;
  const sx = msg.science_x_mm as ArrayLike<number>;
  const sy = msg.science_y_mm as ArrayLike<number>;
  const stars = sx.length;
  if (stars === 0) {
    return undefined;
  }
  const t = event.receiveTime.sec + event.receiveTime.nsec * 1e-9;
  if (t < lastT || sum.length !== 2 * stars) {   // a seek back, or another run: start over
    reset(stars);
  }
  lastT = t;
  const x: number[] = [];
  const y: number[] = [];
  for (let i = 0; i < stars; i++) {
    x.push(sx[i]); y.push(sy[i]);
    sum[i] += sx[i]; sumSq[i] += sx[i] * sx[i];
    sum[stars + i] += sy[i]; sumSq[stars + i] += sy[i] * sy[i];
  }
  times.push(t); xs.push(x); ys.push(y);
  while (t - times[head] > WINDOW_S) {
    for (let i = 0; i < stars; i++) {
      const a = xs[head][i], b = ys[head][i];
      sum[i] -= a; sumSq[i] -= a * a;
      sum[stars + i] -= b; sumSq[stars + i] -= b * b;
    }
    head++;
  }
  if (head > 4096) {   // drop what left the window
    times = times.slice(head); xs = xs.slice(head); ys = ys.slice(head); head = 0;
  }
  const n = times.length - head;
  let total = 0;
  for (let i = 0; i < stars; i++) {
    const mx = sum[i] / n, my = sum[stars + i] / n;
    const vx = Math.max(sumSq[i] / n - mx * mx, 0), vy = Math.max(sumSq[stars + i] / n - my * my, 0);
    total += Math.sqrt(vx + vy);
  }
  const sigmaMm = total / stars;
  return { sigma_sci_arcsec: sigmaMm * arcsecPerMm, sigma_sci_um: sigmaMm * 1e3, window_s: WINDOW_S, samples: n, stars };
}
'''


def plot(title: str, paths) -> dict:
    """A Plot panel of ``paths`` (``(message path, label)``) against the log time."""
    return {'foxglovePanelTitle': title,
            'paths': [{'value': v, 'enabled': True, 'timestampMethod': 'receiveTime', 'label': label}
                      for v, label in paths],
            'showXAxisLabels': True, 'showYAxisLabels': True, 'showLegend': True, 'legendDisplay': 'floating',
            'showPlotValuesInLegend': True, 'isSynced': True, 'xAxisVal': 'timestamp', 'sidebarDimension': 240}


def split(direction: str, first, second, percent: float = 50.0) -> dict:
    return {'direction': direction, 'first': first, 'second': second, 'splitPercentage': percent}


def layout() -> dict:
    cent = {c: T.centroid_topic(c) for c in CAMERAS}
    panels = {
        'Plot!fsc1': plot('FSC1 centroid [mm]', [(f'{cent["fsc1"]}.x_mm', 'x'), (f'{cent["fsc1"]}.y_mm', 'y')]),
        'Plot!fsc2': plot('FSC2 centroid [mm]', [(f'{cent["fsc2"]}.x_mm', 'x'), (f'{cent["fsc2"]}.y_mm', 'y')]),
        'Plot!estimate': plot('Estimate: centroid error [mm]', [(f'{T.ESTIMATE}.x_mm', 'x'),
                                                                 (f'{T.ESTIMATE}.y_mm', 'y')]),
        'Plot!command': plot('FSM command and applied state [rad]', [
            (f'{T.FSM_COMMAND}.tip_rad', 'command tip'), (f'{T.FSM_COMMAND}.tilt_rad', 'command tilt'),
            (f'{T.FSM_STATE}.tip_rad', 'applied tip'), (f'{T.FSM_STATE}.tilt_rad', 'applied tilt')]),
        'Plot!sigma': plot(f'σ of the science field, running {WINDOW_S:g} s [arcsec]', [
            (f'{SCRIPT_OUTPUT}.sigma_sci_arcsec', 'σ̄_sci')]),
        'Plot!modes': plot('Guiding modes (0 track, 1 acquire, 2 lost) and estimator weights', [
            (f'{cent["fsc1"]}.mode', 'FSC1 mode'), (f'{cent["fsc2"]}.mode', 'FSC2 mode'),
            (f'{T.ESTIMATE}.weights[0]', 'weight, 1st input'), (f'{T.ESTIMATE}.weights[1]', 'weight, 2nd input')]),
        'DiagnosticSummary!checks': {'foxglovePanelTitle': 'Input checks (/diagnostics)', 'topicToRender': T.DIAGNOSTICS,
                                     'pinnedIds': [], 'hardwareIdFilter': '', 'sortByLevel': True},
    }
    source = (SCRIPT.replace('@TRUTH@', T.PLANT_TRUTH).replace('@SCENARIO@', T.SCENARIO)
              .replace('@OUTPUT@', SCRIPT_OUTPUT).replace('@WINDOW_S@', f'{WINDOW_S:.1f}'))
    tree = split('column',
                 split('row', 'Plot!fsc1', 'Plot!fsc2'),
                 split('column',
                       split('row', 'Plot!estimate', 'Plot!command'),
                       split('row', 'Plot!sigma', split('row', 'Plot!modes', 'DiagnosticSummary!checks', 60.0), 40.0)),
                 33.0)
    return {'configById': panels, 'globalVariables': {},
            'userNodes': {'fgs-science-field': {'name': 'fgs science field', 'sourceCode': source}},
            'playbackConfig': {'speed': 1.0}, 'layout': tree}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', type=Path, default=REPO / 'docs' / 'foxglove-layout.json')
    args = ap.parse_args(argv)
    args.out.write_text(json.dumps(layout(), indent=2, ensure_ascii=False) + '\n')
    print(args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())

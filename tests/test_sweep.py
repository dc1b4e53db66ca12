"""fgs_nodes.sweep and ``fgs sweep``: SPEC parsing, the plan (product, zip, links, modes, validation before
anything runs), Dask runs equal to the points run one by one (bit-equal), resumption, the CLI with the
focal-plane-size preset, ``--graph`` (node-graph points equal to the engine's, bit for bit), the Parquet table,
the dask-jobqueue SLURM/PBS cluster built from the CLI options, every worker's frozen start-up heap, and
one-line errors for bad options."""
import csv
import json
import math
import shlex
import subprocess
import sys

import pytest

from conftest import REPO_ROOT, pids_with, wait_for

from fgs_nodes import sweep as S
from fgs_nodes.core.scenario import from_document, parse_yaml

BASE = f'{REPO_ROOT}/scenarios/superbit_multi.yaml'


@pytest.mark.parametrize('text,values', [
    ('24:72:8', (24.0, 32.0, 40.0, 48.0, 56.0, 64.0, 72.0)),
    ('0.1:0.3:0.1', (0.1, 0.2, 0.30000000000000004)),
    ('1,2.5,3', (1, 2.5, 3)),
    ('[1.0, 4.0]', (1.0, 4.0)),
    ('[[1.0, 2.0], [3.0]]', ([1.0, 2.0], [3.0])),
    ('7', (7,)),
])
def test_values(text, values):
    assert S.parse_values(text) == values


@pytest.mark.parametrize('text,fragment', [
    ('nan', 'finite'), ('1,.inf', 'finite'), ('3:1:1', 'a <= b'), ('1:2:0', 'step > 0'), ('a:b:c', 'numbers'),
    ('[]', 'non-empty'),
])
def test_bad_values_are_refused(text, fragment):
    with pytest.raises(S.SweepError, match=fragment):
        S.parse_values(text)


@pytest.mark.parametrize('text,link', [
    ('fsc2.position_y_mm=-fsc1.position_y_mm', S.Link('fsc2.position_y_mm', 'fsc1.position_y_mm', -1.0)),
    ('fsc2.position_y_mm=fsc1.position_y_mm', S.Link('fsc2.position_y_mm', 'fsc1.position_y_mm', 1.0)),
    ('optics_plant.science_extent_y_mm=0.5*optics_plant.science_extent_x_mm',
     S.Link('optics_plant.science_extent_y_mm', 'optics_plant.science_extent_x_mm', 0.5)),
    ('a.b=-2*c.d', S.Link('a.b', 'c.d', -2.0)),
])
def test_links(text, link):
    assert S.parse_link(text) == link


def test_plan_product_zip_links_and_modes():
    axes = [S.parse_set('fsc1.position_y_mm=20:40:10'), S.parse_set('optics_plant.science_extent_x_mm=30,40,50')]
    link = S.parse_link('fsc2.position_y_mm=-fsc1.position_y_mm')
    product = S.plan(BASE, axes, [link], seeds=(1, 2), duration_s=2.0)
    assert len(product) == 3 * 3 * 2 * 2 and len({p.key for p in product}) == len(product)
    zipped = S.plan(BASE, axes, [link], seeds=(1,), modes=('multi',), duration_s=2.0, zip_axes=True)
    assert [p.params for p in zipped] == [{'fsc1.position_y_mm': y, 'optics_plant.science_extent_x_mm': x}
                                         for y, x in ((20.0, 30), (30.0, 40), (40.0, 50))]
    for p in product:
        sc = from_document(parse_yaml(p.scenario_yaml))
        assert sc.nodes['fsc2']['position_y_mm'] == -sc.nodes['fsc1']['position_y_mm'] == -p.params['fsc1.position_y_mm']
        assert sc.seed == p.seed and sc.duration_s == 2.0 and sc.nodes['estimator']['mode'] == p.mode
        roles = (sc.nodes['fsc1']['role'], sc.nodes['fsc2']['role'])
        assert roles == (('estimator_input',) * 2 if p.mode == 'multi' else ('passive', 'active'))


@pytest.mark.parametrize('axes,fragment', [
    (['optics_plant.science_extent_x_mm=0,10'], 'science_extent_x_mm=0, seed 1, single: .*expected > 0'),
    (['fsc1.rate_hz=8,500'], 'rate_hz'),
    (['fsc9.rate_hz=8'], "no block 'fsc9'|not a parameter"),
    (['fsc1.colour=1'], 'not a parameter'),
    (['estimator.decay_s=0.5,fast'], r"decay_s=fast, seed 1, single: estimator.decay_s: expected a number, got 'fast'"),
    (['estimator.duration_s=2'], 'estimator.duration_s: a scenario setting, set once for every node: '
                                 'scenario.duration_s'),
])
def test_a_bad_point_is_refused_before_anything_runs(axes, fragment):
    with pytest.raises(S.SweepError, match=fragment):
        S.plan(BASE, [S.parse_set(a) for a in axes], seeds=(1,), duration_s=2.0)


def test_a_point_is_the_base_with_its_overrides():
    """``--set`` paths are ``Scenario.with_overrides``'s: a point is the base with them (and its seed and name)."""
    from fgs_nodes.core.scenario import load_scenario
    (point,) = S.plan(BASE, [S.parse_set('estimator.decay_s=0.5'), S.parse_set('fsc1.noise_px=0.3'),
                             S.parse_set('duration_s=2')], seeds=(4,), modes=('multi',))
    base = load_scenario(BASE)
    want = base.with_overrides({'estimator.decay_s': 0.5, 'fsc1.noise_px': 0.3, 'duration_s': 2, 'seed': 4,
                                'name': f'{base.name}_sweep'})
    assert point.scenario_yaml == want.to_yaml()


def test_zip_needs_equal_lengths():
    with pytest.raises(S.SweepError, match='same number of values'):
        S.plan(BASE, [S.parse_set('fsc1.noise_px=0.1,0.2'), S.parse_set('fsc2.noise_px=0.1')], zip_axes=True)


@pytest.fixture(scope='module')
def small():
    """A small sweep: 2 values x 2 seeds x 2 modes, 5 s each."""
    return S.plan(BASE, [S.parse_set('optics_plant.science_extent_x_mm=36,54')], seeds=(1, 2), duration_s=5.0)


def test_two_dask_workers_give_the_points_run_one_by_one(small, tmp_path):
    rows = S.run_sweep(small, tmp_path / 'sw', workers=2, engine='scalar', log=None)
    assert [r['key'] for r in rows] == [p.key for p in small]
    for p, r in zip(small, rows):
        alone = S.run_point(p.scenario_yaml)
        assert r['sigma_sci_arcsec'] == alone['sigma_sci_arcsec'] and r['fsc_rms_arcsec'] == alone['fsc_rms_arcsec']
        assert math.isfinite(r['sigma_sci_arcsec'])
        assert from_document(parse_yaml(r['scenario_yaml'])).seed == p.seed   # any row re-runs alone
    paths = S.write_outputs(rows, ['optics_plant.science_extent_x_mm'], tmp_path / 'sw')
    assert paths['figure'].stat().st_size > 10_000
    summ = json.loads(paths['summary'].read_text())['points']
    assert [d['params'] for d in summ] == [{'optics_plant.science_extent_x_mm': v} for v in (36, 54)]
    assert all(d['single']['n'] == d['multi']['n'] == d['reduction_pct']['n'] == 2 for d in summ)
    header = paths['csv'].read_text().splitlines()[0].split(',')
    assert header[:4] == ['optics_plant.science_extent_x_mm', 'seed', 'mode', 'sigma_sci_arcsec']


def test_a_batched_sweep_agrees_with_the_points_run_one_by_one(small, tmp_path):
    """The default engine runs the points of one structure as batches (both modes in one, the Kalman points in one
    of their own, dropout points in theirs); points.csv agrees with --engine scalar's to 1e-12 relative, and a point
    the batch does not run (a roll actuator) goes to the scalar engine."""
    pts = (small + S.plan(BASE, [S.parse_set('estimator.gyro_aided=false')], seeds=(3, 4), modes=('kalman',),
                          duration_s=2.0)
           + S.plan(BASE, [S.parse_set('fsc1.dropout_probability=0.2')], seeds=(3, 4), modes=('multi',), duration_s=2.0)
           + S.plan(f'{REPO_ROOT}/scenarios/gigabit_derotator.yaml', [], seeds=(3,), modes=('rigid',), duration_s=1.0))
    said = []
    batched = S.run_sweep(pts, tmp_path / 'b', workers=1, log=said.append)
    assert f'sweep: {len(pts)} points in 4 batches (1 on the scalar engine)' in said
    scalar = S.run_sweep(pts, tmp_path / 's', workers=1, engine='scalar', log=None)
    S.write_outputs(batched, [], tmp_path / 'b')
    S.write_outputs(scalar, [], tmp_path / 's')
    a, b = ((tmp_path / d / 'points.csv').read_text().splitlines() for d in ('b', 's'))
    assert a[0] == b[0] and len(a) == len(b) == len(pts) + 1
    for ra, rb in zip(a[1:], b[1:]):
        for x, y in zip(ra.split(','), rb.split(',')):
            try:
                fx, fy = float(x), float(y)
            except ValueError:
                assert x == y
                continue
            assert abs(fx - fy) <= 1e-12 * abs(fy), (x, y)
    assert batched[-1]['sigma_sci_arcsec'] == scalar[-1]['sigma_sci_arcsec']   # the scalar engine's own


def test_an_interrupted_sweep_resumes_without_re_running_points(small, tmp_path):
    out = tmp_path / 'sw'
    first = S.run_sweep(small, out, workers=1, limit=3, log=None)
    assert len(first) == 3
    with open(out / S.RESULTS, 'a') as f:      # a killed sweep can leave a cut last line
        f.write('{"key": "cut')
    said = []
    rows = S.run_sweep(small, out, workers=1, log=said.append)
    assert said[0] == f'sweep: {len(small)} points, 3 already in {out}, {len(small) - 3} to run'
    assert [r['key'] for r in rows] == [p.key for p in small]
    again = S.run_sweep(small, out, workers=1, log=None)
    assert again == rows
    keys = [json.loads(line)['key'] for line in (out / S.RESULTS).read_text().splitlines() if line.endswith('}')]
    assert sorted(keys) == sorted(p.key for p in small), 'each point ran exactly once'


@pytest.mark.timeout(300)
def test_fgs_sweep_focal_plane_size_preset(tmp_path):
    out = tmp_path / 'fps'
    r = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'sweep', '--preset', 'focal-plane-size', '--points', '3',
                        '--seeds', '1', '--duration-s', '30', '--workers', '2', '--out', str(out)],
                       capture_output=True, text=True, timeout=280, cwd=REPO_ROOT)
    assert r.returncode == 0, r.stderr
    assert 'sweep: 6 points in 1 batch (0 on the scalar engine)' in r.stderr, r.stderr
    assert 'sweep batches: 1/1 (100 %)' in r.stderr and 'ETA' in r.stderr
    summ = json.loads((out / 'summary.json').read_text())['points']
    halves = [d['params']['fsc1.position_y_mm'] for d in summ]
    assert halves == [20.3, 47.65, 75.0]
    red = [d['reduction_pct']['mean'] for d in summ]
    assert red[-1] > red[0] + 20, f'the benefit grows with focal-plane size: {red}'
    assert (out / 'sweep.png').is_file()
    # a finished sweep run again runs nothing
    r2 = subprocess.run([sys.executable, '-m', 'fgs_nodes.cli', 'sweep', '--preset', 'focal-plane-size', '--points',
                         '3', '--seeds', '1', '--duration-s', '30', '--out', str(out)],
                        capture_output=True, text=True, timeout=120, cwd=REPO_ROOT)
    assert r2.returncode == 0 and '6 already in' in r2.stderr and '0 to run' in r2.stderr, r2.stderr


def test_graph_sweep_equals_the_engine_bit_for_bit(tmp_path, procs):
    """``--graph``: 2 points (single, multi; 3 s, lockstep) on 2 workers, each a node graph on its own leased ROS
    domain, give the engine's metrics bit for bit, keep each point's bag under runs/<key>-<mode>, leave no node
    running; a re-run runs nothing, and the folder is refused to a sweep on the engine."""
    out = tmp_path / 'sw'
    cmd = [sys.executable, '-m', 'fgs_nodes.cli', 'sweep', BASE, '--duration-s', '3', '--graph', '--workers', '2',
           '--out', out]
    p = procs.start(cmd, name='fgs_sweep')
    wait_for(lambda: p.popen.poll() is not None, 200, 'fgs sweep --graph to end\n' + procs.describe())
    assert p.popen.returncode == 0, p.describe()
    assert 'sweep points: 2/2 (100 %)' in p.stderr(), p.describe()
    points = S.plan(BASE, duration_s=3.0)
    rows = [json.loads(line) for line in (out / S.RESULTS).read_text().splitlines()]
    assert sorted(r['key'] for r in rows) == sorted(q.key for q in points) and len(points) == 2
    for r in rows:
        engine = S.run_point(r['scenario_yaml'])
        assert r['runner'] == 'graph'
        assert r['sigma_sci_arcsec'] == engine['sigma_sci_arcsec'], r['mode']
        assert r['fsc_rms_arcsec'] == engine['fsc_rms_arcsec'], r['mode']
        run_dir = out / 'runs' / f"{r['key']}-{r['mode']}"
        assert r['run_dir'] == str(run_dir.resolve())
        assert (run_dir / 'bag' / 'metadata.yaml').is_file()
        summary = json.loads((run_dir / 'summary.json').read_text())
        assert summary['exit_code'] == 0 and summary['mode'] == 'lockstep' and summary['domain_id'] == r['domain_id']
    assert not pids_with(str(out / 'runs')), 'every node of the sweep exited'
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=REPO_ROOT)
    assert again.returncode == 0 and '2 already in' in again.stderr and '0 to run' in again.stderr, again.stderr
    engine = subprocess.run(cmd[:cmd.index('--graph')] + cmd[cmd.index('--graph') + 1:], capture_output=True,
                            text=True, timeout=120, cwd=REPO_ROOT)
    assert engine.returncode == 2 and engine.stderr.strip().splitlines() == [
        f'fgs sweep: --out {out}: holds points run on the node graph; a sweep without --graph needs a folder of '
        'its own'], engine.stderr


def test_parquet_table_equals_the_csv_table(tmp_path):
    """points.parquet (pyarrow) read back has the CSV's columns in its order and the same values (numbers
    equal, text equal); a column pyarrow cannot type (numbers and text) is kept as the CSV's text."""
    import pyarrow.parquet as pq
    points = S.plan(BASE, [S.parse_set('optics_plant.science_extent_x_mm=36,54.5')], seeds=(1,), modes=('single',),
                    duration_s=2.0)
    rows = [{'key': q.key, 'params': q.params, 'seed': q.seed, 'mode': q.mode, **S.run_point(q.scenario_yaml)}
            for q in points]
    paths = S.write_outputs(rows, ['optics_plant.science_extent_x_mm'], tmp_path)
    with open(paths['csv'], newline='') as f:
        reader = csv.DictReader(f)
        csv_cols, csv_rows = reader.fieldnames, list(reader)
    table = pq.read_table(paths['parquet'])
    assert table.column_names == csv_cols and table.num_rows == len(csv_rows) == 2
    assert str(table.schema.field('optics_plant.science_extent_x_mm').type) == 'double'
    assert str(table.schema.field('seed').type) == 'int64'
    for pr, cr in zip(table.to_pylist(), csv_rows):
        for c in csv_cols:
            if isinstance(pr[c], str):
                assert pr[c] == cr[c], c
            else:
                assert pr[c] == float(cr[c]), c          # CSV floats are repr: they read back bit-equal
    mixed = S.write_parquet([{'a': 1, 'b': 'x'}, {'a': 'two'}], ['a', 'b'], tmp_path / 'mixed.parquet')
    assert pq.read_table(mixed).to_pylist() == [{'a': '1', 'b': 'x'}, {'a': 'two', 'b': None}]


def test_the_figure_process_draws_the_figure_drawn_in_process(tmp_path):
    """sweep.png from FigureProcess (forked, matplotlib imported beside the sweep) is the in-process figure byte for
    byte; a process that cannot draw (its pipe closed) leaves the caller to draw it."""
    from fgs_nodes.sweep.outputs import FigureProcess
    rows = [{'key': f'k{i}', 'params': {'fsc1.position_y_mm': y}, 'seed': seed, 'mode': mode,
             'sigma_sci_arcsec': 0.1 + 0.01 * i, 'fsc_rms_arcsec': {'fsc1': 0.2}}
            for i, (y, seed, mode) in enumerate((y, s, m) for y in (10.0, 20.0) for s in (1, 2) for m in ('single', 'multi'))]
    out = {k: tmp_path / k for k in ('own', 'forked', 'closed')}
    for k, d in out.items():
        d.mkdir()
        fig = None if k == 'own' else FigureProcess()
        if k == 'closed':
            fig.close()
        S.write_outputs(rows, ['fsc1.position_y_mm'], d, title='t', zipped=True, figure=fig)
    own = (out['own'] / 'sweep.png').read_bytes()
    assert own and (out['forked'] / 'sweep.png').read_bytes() == own == (out['closed'] / 'sweep.png').read_bytes()



@pytest.mark.parametrize('modes', [('rigid',), ('kalman',), ('single', 'multi', 'kalman')])
def test_the_figure_draws_every_estimator_mode_swept(tmp_path, modes):
    """A sweep of rigid or kalman points (no single/multi pair) draws their curves: a legend with entries, not an
    empty panel and matplotlib's 'No artists with labels' warning."""
    import warnings
    rows = [{'key': f'k{i}', 'params': {'fsc1.position_y_mm': y}, 'seed': 1, 'mode': mode,
             'sigma_sci_arcsec': 0.1 + 0.01 * i, 'fsc_rms_arcsec': {'fsc1': 0.2}}
            for i, (y, mode) in enumerate((y, m) for y in (10.0, 20.0) for m in modes)]
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        paths = S.write_outputs(rows, ['fsc1.position_y_mm'], tmp_path, title='t', zipped=True)
    assert (tmp_path / 'sweep.png').is_file(), paths

JOB_ARGS = ['--jobs', '3', '--job-cores', '4', '--job-memory', '16GB', '--job-walltime', '02:00:00',
            '--job-queue', 'normal', '--job-account', 'astro', '--job-interface', 'lo']


@pytest.mark.parametrize('system,extra,expected', [
    ('slurm', '--constraint=cpu', ['#SBATCH -p normal', '#SBATCH -A astro', '#SBATCH --cpus-per-task=4',
                                   '#SBATCH --mem=15G', '#SBATCH -t 02:00:00', '#SBATCH --constraint=cpu']),
    ('pbs', '-l place=scatter', ['#PBS -q normal', '#PBS -A astro', '#PBS -l select=1:ncpus=4:mem=15GB',
                                 '#PBS -l walltime=02:00:00', '#PBS -l place=scatter']),
])
def test_jobqueue_cluster_from_the_cli_options(system, extra, expected, tmp_path):
    """``--jobqueue slurm|pbs`` and the --job-* options build a dask-jobqueue cluster whose job script asks for
    the resources and runs 4 single-threaded workers with the sweep's worker settings (nothing is submitted)."""
    from fgs_nodes.cli import build_parser
    from fgs_nodes.cli.sweep import _jobqueue
    from fgs_nodes.cluster import jobqueue_cluster
    args = build_parser().parse_args(['sweep', BASE, '--out', str(tmp_path), '--jobqueue', system, *JOB_ARGS,
                                      f'--job-extra={extra}'])
    spec = _jobqueue(args)
    assert (spec.system, spec.jobs, spec.cores) == (system, 3, 4)
    cluster = jobqueue_cluster(spec)
    try:
        script = cluster.job_script()
        assert cluster.scheduler_address.startswith('tcp://127.0.0.1:')
    finally:
        cluster.close()
    lines = script.splitlines()
    for line in expected + ['export OMP_NUM_THREADS=1', 'export DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False']:
        assert line in lines, (line, script)
    worker = [line for line in lines if 'distributed.cli.dask_worker' in line]
    assert len(worker) == 1 and worker[0].startswith(sys.executable), script
    assert all(a in worker[0].split() for a in ('--nworkers', '4', '--nthreads', '1', '--nanny')), worker


def test_a_jobqueue_sweep_runs_on_the_job_scripts_workers(small, tmp_path, monkeypatch):
    """dask-jobqueue 0.9.0 with the pinned distributed, through run_sweep's cluster path: the SLURM cluster's jobs
    are started here by hand from its job script (as the batch system would; loopback, nothing submitted), their
    workers join, and the sweep's rows equal the points run one by one."""
    from fgs_nodes import cluster as C
    started, scaled = [], []
    make = C.jobqueue_cluster

    def by_hand(spec):
        cluster = make(spec)

        def scale(jobs=0, **_):      # close() scales to 0 jobs
            scaled.append(jobs)
            line = next(x for x in cluster.job_script().splitlines() if 'distributed.cli.dask_worker' in x)
            started.extend(subprocess.Popen(shlex.split(line), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                            start_new_session=True) for _ in range(jobs))
        cluster.scale = scale
        return cluster
    monkeypatch.setattr(C, 'jobqueue_cluster', by_hand)
    said = []
    try:
        rows = S.run_sweep(small[:2], tmp_path / 'sw', jobqueue=C.JobQueue('slurm', jobs=1, cores=2, memory='2GiB',
                                                                          interface='lo'), engine='scalar',
                           log=said.append)
    finally:
        for w in started:            # the workers leave with their scheduler (closed by run_sweep)
            try:
                w.wait(timeout=30)
            except subprocess.TimeoutExpired:
                w.kill()
                w.wait()
    assert scaled[0] == 1 and len(started) == 1
    assert any(x.startswith('slurm: 1 job(s) of 2 worker(s) submitted, scheduler tcp://127.0.0.1:') for x in said)
    for p, r in zip(small, rows):
        alone = S.run_point(p.scenario_yaml)
        assert r['sigma_sci_arcsec'] == alone['sigma_sci_arcsec'] and r['fsc_rms_arcsec'] == alone['fsc_rms_arcsec']


def test_every_worker_runs_with_its_start_up_heap_frozen_on_a_local_cluster_and_behind_a_scheduler():
    """fgs_nodes.cluster.freeze_heap_plugin reaches each worker (benchmarks/sweep.py measures what it saves):
    on the LocalCluster it makes, and on a cluster made elsewhere whose scheduler it is given (and a second
    client of that scheduler leaves it so). The count is of objects still alive in the permanent generation:
    frozen objects that are freed leave it, so it is held to a floor, not to a value."""
    import gc
    from dask.distributed import Client, LocalCluster
    from fgs_nodes import cluster as C
    c, cluster = C.client(workers=2)
    try:
        counts = c.run(gc.get_freeze_count)
    finally:
        c.close()
        cluster.close()
    assert len(counts) == 2 and all(n > 10_000 for n in counts.values()), counts
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as plain, \
            Client(plain) as theirs:
        assert list(theirs.run(gc.get_freeze_count).values()) == [0]
        ours, none = C.client(scheduler=plain.scheduler_address)
        try:
            assert none is None
            frozen = list(ours.run(gc.get_freeze_count).values())
            assert frozen[0] > 10_000, frozen
        finally:
            ours.close()
        again, _ = C.client(scheduler=plain.scheduler_address)
        try:
            still = list(again.run(gc.get_freeze_count).values())
            assert len(still) == len(frozen) == 1 and still[0] > 10_000, still
        finally:
            again.close()


@pytest.fixture(scope='module')
def realtime_base(tmp_path_factory):
    path = tmp_path_factory.mktemp('rt') / 'realtime.yaml'
    path.write_text(f'scenario:\n  extends: {BASE}\n  name: realtime\n  time_mode: realtime\n')
    return path


@pytest.mark.parametrize('argv,fragment', [
    (['--jobqueue', 'lsf'], "argument --jobqueue: invalid choice: 'lsf'"),
    (['--jobqueue', 'slurm', '--jobs', '0'], 'argument --jobs: expected an integer > 0'),
    (['--jobs', '2'], '--jobs: needs --jobqueue slurm|pbs'),
    (['--job-queue', 'normal'], '--job-queue: needs --jobqueue'),
    (['--jobqueue', 'pbs', '--job-memory', 'lots'], "--job-memory 'lots': expected a size such as 16GB"),
    (['--jobqueue', 'slurm', '--job-walltime', '2h'], "--job-walltime '2h': expected [D-]HH:MM:SS"),
    (['--jobqueue', 'slurm', '--job-account', 'a b'], "--job-account 'a b': expected a name without spaces"),
    (['--jobqueue', 'slurm', '--workers', '2'], '--jobqueue slurm with --workers: expected one of them'),
    (['--jobqueue', 'slurm', '--scheduler', 'tcp://127.0.0.1:1'], 'with --scheduler: expected one of them'),
    (['--graph', '--set', 'scenario.time_mode=realtime'], "--graph: point scenario.time_mode=realtime, seed 1, "
                                                          "single: scenario.time_mode is 'realtime', expected "
                                                          "'lockstep'"),
    (['--graph', 'REALTIME'], "--graph: point seed 1, single: scenario.time_mode is 'realtime', expected 'lockstep'"),
    (['--workers', '0'], 'argument --workers: expected an integer > 0'),
    (['--scheduler', 'tcp://127.0.0.1:1', '--workers', '2'], '--scheduler tcp://127.0.0.1:1 with --workers 2: expected '
                                                             'one of them'),
])
def test_bad_options_are_one_line_naming_the_option(argv, fragment, tmp_path, capsys, realtime_base):
    """Every bad option: exit 2 and one line on stderr naming it and what was expected, before anything runs."""
    from fgs_nodes.cli import main
    base = [str(realtime_base)] if 'REALTIME' in argv else [BASE]
    argv = [a for a in argv if a != 'REALTIME']
    try:
        code = main(['sweep', *base, '--duration-s', '2', '--out', str(tmp_path / 'sw'), *argv])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and fragment in err and 'Traceback' not in err, err
    assert not (tmp_path / 'sw').exists(), 'nothing ran'

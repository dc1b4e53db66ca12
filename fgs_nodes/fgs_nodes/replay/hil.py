"""``fgs hil``: the live estimator and FSM controller (the units under test) on a recorded run.

The recorded camera centroids stand in for the camera nodes, in the graph's
lockstep handshake: for each step k the driver (this process) publishes
``/clock`` = t_k, then for every replaced camera the recorded centroids read
out in step k (the recorded CDR bytes, untouched) and the camera's StepAck(k)
with ``frames_published`` (the recorded ack; else counted from the centroid
stamps, which are t_k in lockstep). The estimator waits for exactly those, as
it does with live cameras. The driver runs at most ``RUN_AHEAD_STEPS`` ahead
of the controller's FsmState (like the coordinator) and records everything
(its own output and the units' Estimate / FsmCommand / FsmState) to a new bag.
Then it compares the new FsmCommand with the recorded one per axis: rms and
max difference and the time of the first divergence. Replaying a lockstep run
into the same estimator and controller reproduces the commands exactly.

The plant is not live: the recorded centroids came from the recorded loop, so
a changed unit (``--estimator multi``) is tested open loop on that data.

``time_mode='realtime'`` (``fgs hil --time-mode realtime``): the units run in
realtime and the driver publishes the same per-step messages on the wall clock,
at ``epoch + k dt`` (absolute deadlines), the centroids' stamps re-based to the
new epoch (``/clock`` carries the epoch first, then the wall time at 10 Hz, as
the coordinator does). Timing now matters, so the comparison is statistical
(:func:`realtime_comparison`): rms difference per axis, the lag of the new
commands by cross-correlation, and σ̄_sci re-evaluated through the plant model
on the recorded attitude and the new FSM angles; and the loop's latency, the
driver's send time of a step's centroids to its receive time of that step's
FsmCommand, beside the floor measured in the same run: the driver's own
lateness against its deadlines.
"""
from __future__ import annotations

import json
import sys

import numpy as np

from . import ReplayError
from .hilcompare import compare, realtime_comparison
from .hildriver import HilError, _Driver, _RealtimeDriver
from .hilplan import _steps_of, plan

UNITS = ('estimator', 'fsm_controller')


def run_hil(bag_path, *, replace, estimator=None, out_dir, tolerance_rad=0.0, timeout_s=None, progress=True,
            domain_id=None, time_mode='lockstep', external=False) -> dict:
    """Run the units under test on a recorded run; returns the report (also ``<out>/report.json``).

    ``time_mode`` (keyword only): ``lockstep`` (exact: the commands are compared step for step with
    ``tolerance_rad``) or ``realtime`` (the units on the wall clock; the report adds
    ``realtime`` = :func:`realtime_comparison` and the latency beside the floor). ``external``
    (keyword only; ``fgs hil --external``): start no units; the device under test, started by the
    user on the domain (``domain_id`` then required) with the run's parameters (written to
    ``<out>/params/``), is what the driver plays to and records."""
    from .. import graph as L
    if time_mode not in ('lockstep', 'realtime'):
        raise ReplayError(f'--time-mode: expected lockstep or realtime, got {time_mode!r}')
    if external and domain_id is None:
        raise ReplayError('--external: give --domain-id, the domain the units under test are on')
    p = plan(bag_path, replace, estimator)
    if time_mode == 'realtime':
        p['scenario'] = p['scenario'].with_overrides(time_mode='realtime')
    sc = p['scenario']
    try:
        out = L.prepare_run_dir(out_dir, sc)
    except FileExistsError as exc:
        raise ReplayError(str(exc)) from None
    note = {'command': 'fgs hil', 'scenario': sc.name, 'run_dir': str(out)}
    try:  # claimed until every unit has exited; the units die with this process (graph.processes.spawn)
        lease = L.lease_domain(claim=note) if domain_id is None else L.claim_domain(domain_id, info=note)
    except L.DomainBusy as exc:
        raise HilError(str(exc)) from None
    domain_id = lease.domain_id
    if timeout_s is None:
        timeout_s = 120.0 + 2.0 * p['K'] * sc.dt_s
    procs = []
    driver = None
    info = {}
    error = None
    try:
        specs = [L.NodeSpec(u, u, sc.ros_parameters(u)) for u in UNITS]
        if external:   # the user's device under test: its parameters are written, nothing is started
            for spec in specs:
                L.write_params(out, spec, time_mode=time_mode)
            if progress:
                print(f'fgs hil: waiting for the units under test on ROS domain {domain_id} (parameters in '
                      f'{out / "params"})', file=sys.stderr, flush=True)
        else:
            L.start_nodes(specs, out, time_mode=time_mode, env=L.ros_env(domain_id), echo=progress, started=procs,
                          lease=lease)
        driver = (_RealtimeDriver if time_mode == 'realtime' else _Driver)(p, domain_id, out / 'bag')
        if progress:
            print(f'fgs hil: {p["bag"].path} -> {out}: {p["K"]} steps, replacing {",".join(p["replace"])}, '
                  f'estimator {sc.nodes["estimator"]["mode"]}', file=sys.stderr, flush=True)
        info = driver.run(timeout_s, procs)
    except HilError as exc:
        error = str(exc)
    finally:
        L.stop(procs)
        for pr in procs:
            pr.close()
        if driver is not None:
            driver.close()
        lease.release()
    new = np.array([driver.cmd[k] for k in range(_steps_of(driver.cmd))], float).reshape(-1, 2) if driver else np.zeros((0, 2))
    comparison = compare(p['recorded_cmd'], new, sc.dt_s, tolerance_rad)
    report = {'ok': error is None and comparison['steps_new'] >= p['K'], 'error': error,
              'recorded_bag': str(p['bag'].path), 'new_bag': str(out / 'bag'), 'replaced': p['replace'],
              'estimator': sc.nodes['estimator']['mode'], 'steps': p['K'], 'domain_id': domain_id,
              'time_mode': time_mode, 'external': bool(external), **info, 'comparison': comparison}
    if time_mode == 'realtime' and driver is not None:
        def series(d):
            return np.array([d.get(k, (np.nan, np.nan)) for k in range(p['K'])], float).reshape(-1, 2)
        steps_missing = [k for k in range(p['K']) if k not in driver.cmd]
        report['ok'] = error is None and len(steps_missing) <= 0.01 * p['K']   # realtime: a few may be skipped
        report['realtime'] = {**realtime_comparison(p, series(driver.cmd), series(driver.fsm)), **driver.latency(),
                              'steps_without_command': len(steps_missing)}
    from ..bag.files import atomic_write_text
    atomic_write_text(out / 'report.json', json.dumps(report, indent=2))
    if error is not None:
        raise HilError(error)
    return report

"""``fgs run --pin-cpus`` (issue 13): which CPUs each process gets (``graph.run.cpu_plan``), and a pinned
lockstep run, every process on its planned CPUs as the OS reports them, records the engine's bag."""
import os
from pathlib import Path

import pytest
from conftest import REPO_ROOT
from engine_compare import assert_bag_equals_engine

from fgs_nodes.core.scenario import load_scenario
from fgs_nodes.graph.run import cpu_plan, graph_nodes, loop_camera_order, run_scenario

MULTI = f'{REPO_ROOT}/scenarios/superbit_multi.yaml'


def _specs(compose=False):
    sc = load_scenario(MULTI)
    return sc, graph_nodes(sc, Path('/tmp/x'), compose=compose)


@pytest.mark.parametrize('cpus,expected', [
    # fsc2 (20 Hz) closes the loop more often than fsc1 (8 Hz): it takes the loop's CPU
    ((0, 1), {'optics_plant': (0,), 'estimator': (0,), 'fsm_controller': (0,), 'fsc2': (0,), 'fsc1': (1,),
              'recorder': (1,), 'disturbance': (1,), 'lockstep_clock': (1,)}),
    ((5, 3, 7), {'optics_plant': (3,), 'estimator': (3,), 'fsm_controller': (3,), 'fsc2': (3,), 'fsc1': (5, 7),
                 'recorder': (5, 7), 'disturbance': (5, 7), 'lockstep_clock': (5, 7)}),
    ((2,), {}),        # one CPU: nothing to pin
])
def test_the_loop_shares_the_first_cpu_and_the_cameras_alternate(cpus, expected):
    sc, specs = _specs()
    assert loop_camera_order(sc) == ['fsc2', 'fsc1']
    assert cpu_plan(specs, loop_camera_order(sc), cpus) == expected


def test_the_estimator_s_inputs_come_first_fastest_first():
    sc = load_scenario(f'{REPO_ROOT}/scenarios/superbit_single.yaml')
    inputs = sc.nodes['estimator']['inputs']
    order = loop_camera_order(sc)
    assert sorted(order) == sorted(sc.cameras) and set(order[:len(inputs)]) == set(inputs), (order, inputs)


def test_a_composed_process_is_the_loop():
    sc, specs = _specs(compose=True)
    assert cpu_plan(specs, loop_camera_order(sc), (0, 1)) == {'composed': (0,), 'recorder': (1,), 'lockstep_clock': (1,)}


def test_a_pinned_lockstep_run_puts_every_process_on_its_cpus_and_records_the_engine_s_bag(tmp_path, ros_domain):
    cpus = sorted(os.sched_getaffinity(0))
    sc = load_scenario(MULTI, duration_s=2.0)
    s = run_scenario(sc, out_dir=tmp_path / 'run', domain_id=ros_domain, progress=False, timeout_s=120,
                     pin_cpus=True)
    assert s.ok, s.message
    plan = cpu_plan(graph_nodes(sc, tmp_path / 'run'), loop_camera_order(sc), cpus)
    got = {n: tuple(c) for n, c in s.data['cpu_affinity'].items()}
    assert got == ({n: plan[n] for n in got} if plan else {n: tuple(cpus) for n in got}), got
    assert len(got) == 8
    assert_bag_equals_engine(s.bag_path, steps=200)

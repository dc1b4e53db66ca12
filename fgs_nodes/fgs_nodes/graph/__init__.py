"""Starting and supervising the FGS node graph (no rclpy: nodes are separate processes).

How a node process is started, supervised and stopped, used by ``fgs run``, ``fgs hil``,
the ROS 2 launch file and the tests:

- :mod:`.domain`: the ROS_DOMAIN_ID lease and a graph's claim of it (:func:`lease_domain`,
  :func:`claim_domain`, :func:`domain_holder`);
- :mod:`.specs`: a node's spec, environment, run folder, params file and command line
  (:class:`NodeSpec`, :func:`ros_env`, :func:`prepare_run_dir`, :func:`write_params`,
  :func:`node_command`);
- :mod:`.processes`: starting and stopping node processes (:func:`spawn`, :func:`start_nodes`,
  :func:`stop`). Nodes die with their launcher (parent-death signal) and hold its domain claim
  until the last one exits;
- :mod:`.supervise`: when a run is over (:class:`GraphEvents`, :func:`supervise`,
  :func:`await_domain_clear`);
- :mod:`.run`: :func:`run_scenario`, the launcher behind ``fgs run``, and
  :func:`graph_nodes`, the node specs of a scenario's run (:func:`parse_foxglove`: the address of its
  Foxglove bridge);
- :mod:`.summary`: its result, :class:`RunSummary` and ``summary.json``.
"""
from .domain import DomainBusy, DomainLease, claim_domain, domain_holder, lease_domain
from .processes import NodeProcess, spawn, start_nodes, stop
from .specs import NodeSpec, executable, node_command, prepare_run_dir, ros_env, uses_sim_time, write_params
from .supervise import GraphEvents, Outcome, await_domain_clear, conflict_message, supervise
from .run import RunSummary, default_timeout_s, graph_nodes, load_run_scenario, parse_foxglove, run_scenario

__all__ = ['DomainBusy', 'DomainLease', 'GraphEvents', 'NodeProcess', 'NodeSpec', 'Outcome', 'RunSummary',
           'await_domain_clear', 'claim_domain', 'conflict_message', 'default_timeout_s',
           'domain_holder', 'executable', 'graph_nodes', 'lease_domain', 'load_run_scenario', 'node_command',
           'parse_foxglove', 'prepare_run_dir', 'ros_env', 'run_scenario', 'spawn', 'start_nodes', 'stop', 'supervise',
           'uses_sim_time', 'write_params']

"""Starting and supervising the FGS node graph (no rclpy: nodes are separate processes).

- :mod:`.processes`: how a node process is started, supervised and stopped
  (:func:`ros_env`, :func:`write_params`, :func:`spawn`, :func:`supervise`,
  :func:`stop`, :func:`lease_domain`, :func:`claim_domain`), used by ``fgs run``,
  ``fgs hil``, the ROS 2 launch file and the tests. Nodes die with their launcher
  (parent-death signal) and hold its domain claim until the last one exits.
- :mod:`.run`: :func:`run_scenario`, the launcher behind ``fgs run``, and
  :func:`graph_nodes`, the node specs of a scenario's run.
"""
from .processes import (DomainBusy, DomainLease, GraphEvents, NodeProcess, NodeSpec, Outcome, await_domain_clear,
                        claim_domain, conflict_message, domain_holder, executable, lease_domain,
                        node_command, prepare_run_dir, ros_env, spawn, start_nodes, stop, supervise, uses_sim_time,
                        write_params)
from .run import RunSummary, default_timeout_s, graph_nodes, load_run_scenario, run_scenario

__all__ = ['DomainBusy', 'DomainLease', 'GraphEvents', 'NodeProcess', 'NodeSpec', 'Outcome', 'RunSummary',
           'await_domain_clear', 'claim_domain', 'conflict_message', 'default_timeout_s',
           'domain_holder', 'executable', 'graph_nodes', 'lease_domain', 'load_run_scenario', 'node_command',
           'prepare_run_dir', 'ros_env', 'run_scenario', 'spawn', 'start_nodes', 'stop', 'supervise',
           'uses_sim_time', 'write_params']

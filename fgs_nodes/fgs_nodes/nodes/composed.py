"""composed: several FGS nodes in one process, on one executor (issue 13; ``fgs run --compose``).

What ROS 2 components are in C++: each node is the same class a node process runs
(:data:`NODE_CLASSES`), constructed with its own name, namespace and params file
(rclpy ``cli_args``), and all of them spin on one executor (:func:`.spin.spin_node`).
The topics stay on the wire (rclpy has no intra-process transport), so
``ros2 topic`` sees the same graph and the recorder, which stays a process of its
own (a crash here loses no recorded data), records the same messages.

Command line (the launcher writes it; ``--node`` once per node)::

    composed --node NAME=TYPE=PARAMS_FILE [--node ...] [--namespace NS]

A node that cannot start (a bad parameter) stops the process with its message, exit 1.
SIGINT/SIGTERM end it in order, exit 0, as every node.
"""
from __future__ import annotations

import argparse
import importlib
import sys

import rclpy
from rclpy.executors import ExternalShutdownException

from .. import topics as T
from .parameters import ParameterError
from .signals import watch_signals
from .spin import exit_process, spin_node

NODE_CLASSES = {
    'disturbance': 'fgs_nodes.nodes.disturbance:Disturbance',
    'optics_plant': 'fgs_nodes.nodes.optics_plant:OpticsPlant',
    'fsc_camera': 'fgs_nodes.nodes.fsc_camera:FscCamera',
    'estimator': 'fgs_nodes.nodes.estimator:Estimator',
    'fsm_controller': 'fgs_nodes.nodes.fsm_controller:FsmController',
    'gyro': 'fgs_nodes.nodes.gyro:Gyro',
    'roll_actuator': 'fgs_nodes.nodes.roll_actuator:RollActuatorNode',
}
"""Node type -> ``module:Class`` of the nodes a composed process can hold (the scenario's nodes; the
coordinator and the recorder run as processes of their own)."""


def node_class(node_type: str):
    """The ``FgsNode`` subclass of ``node_type`` (:data:`NODE_CLASSES`)."""
    module, cls = NODE_CLASSES[node_type].split(':')
    return getattr(importlib.import_module(module), cls)


def cli_args(name: str, params_file: str, namespace: str = '/') -> list[str]:
    """The ROS arguments of one node in the process: its name and namespace (:func:`fgs_nodes.topics.node_remaps`,
    as a node process gets them) and params file."""
    return ['--ros-args', *T.node_remaps(name, namespace), '--params-file', params_file]


def _node_spec(text: str) -> tuple[str, str, str]:
    parts = text.split('=', 2)
    if len(parts) != 3 or not all(parts) or parts[1] not in NODE_CLASSES:
        raise argparse.ArgumentTypeError(f'expected NAME=TYPE=PARAMS_FILE with TYPE one of '
                                         f'{", ".join(NODE_CLASSES)}, got {text!r}')
    return parts[0], parts[1], parts[2]


def main(args=None) -> int:
    argv = list(sys.argv[1:] if args is None else args)
    ap = argparse.ArgumentParser(prog='composed', description=__doc__.splitlines()[0])
    ap.add_argument('--node', type=_node_spec, action='append', required=True, metavar='NAME=TYPE=PARAMS_FILE')
    ap.add_argument('--namespace', default='/')
    opts = ap.parse_args(argv)
    watch_signals()
    rclpy.init(args=[])
    nodes = []
    rc = 0
    try:
        for name, node_type, params_file in opts.node:
            nodes.append(node_class(node_type)(cli_args=cli_args(name, params_file, opts.namespace)))
        for n in nodes:
            n.announce()
        spin_node(nodes)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as exc:
        print(exc, file=sys.stderr, flush=True)
        rc = 1
    finally:
        for n in nodes:
            n.stop_threads()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
    exit_process(rc)


if __name__ == '__main__':
    sys.exit(main())

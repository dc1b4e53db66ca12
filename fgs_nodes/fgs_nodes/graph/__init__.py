"""Starting and supervising the FGS node graph (no rclpy: nodes are separate processes).

- :mod:`.run`: :func:`run_scenario`, the launcher behind ``fgs run``.
"""
from .run import RunSummary, run_scenario

__all__ = ['RunSummary', 'run_scenario']

"""``fgs sweep``: any scenario parameter over a range, every estimator mode at every point, on Dask.

A sweep is a base scenario, axes (``--set block.key=SPEC``), links
(``--link target=FACTOR*source``: e.g. FSC2 at minus FSC1's position), seeds and
estimator modes. :func:`plan` expands them into points (the Cartesian product of
the axes, or the axes zipped), each a complete, validated scenario, before
anything runs; :func:`run_sweep` runs the points on a Dask distributed cluster
(an in-process ``LocalCluster`` on the machine's cores by default, or any
scheduler address), appends each result to ``points.jsonl`` as it arrives (a
restarted sweep skips what is there), and writes the tidy table
``points.csv`` and ``points.parquet`` (the same columns), ``summary.json`` (seed
mean, min and max per point) and ``sweep.png``. On a batch system, dask-jobqueue's
SLURM and PBS clusters run the same path (:class:`~fgs_nodes.cluster.JobQueue`).

Every row holds its full resolved scenario (``points.jsonl``), so any point can be
re-run alone with ``fgs run`` or ``fgs engine-record``. Points run on the
reference engine (:func:`run_point`), or with ``graph`` on the ROS 2 node graph in
lockstep (:class:`GraphRunner`: one graph per worker at a time, each on a ROS
domain leased for it, its bag kept under ``<out>/runs/``), whose metrics are the
engine's bit for bit; the same point gives the same metrics wherever it runs.

The modules: :mod:`.spec` (axes, links, seeds from the command line), :mod:`.plan` (the points),
:mod:`.run` (running them: :func:`run_point`, :class:`GraphRunner`, :func:`run_sweep`), :mod:`.outputs`
(the tables, summary and figure), and the presets :mod:`.focal_plane`, :mod:`.trade` (the guide-star
trade, with its own table and figure) and :mod:`.roll` (the roll actuator's bandwidth).

SPEC: ``a:b:step`` (a to b inclusive), ``v1,v2,...`` (a list), ``[v1, v2]`` (a
YAML list), or one value. ``block.key`` is a path of
:meth:`~fgs_nodes.core.scenario.Scenario.with_overrides`: ``block`` a node block
(``optics_plant``, ``fsc1``, ...) or ``scenario``, or a bare ``scenario:`` key.
"""
from .focal_plane import focal_plane_size
from .outputs import summarise, tidy, write_outputs, write_parquet
from .plan import Point, plan, point_key
from .roll import (REQUIREMENT_ARCSEC, ROLL_AXES, ROLL_BANDWIDTHS_HZ, ROLL_SCENARIOS, roll_actuator_bandwidth, roll_table,
                   write_roll)
from .run import (ENGINES, RESULTS, RUNS, GraphRunner, batches, check_graph, load_done, point_metrics, run_point,
                  run_points, run_sweep)
from .spec import Axis, Link, SweepError, parse_link, parse_set, parse_values, seeds_of
from .trade import (TRADE_AXES, TRADE_MAGS, TRADE_MIN_SNR, TRADE_RATES_HZ, TRADE_SCENARIOS, TRADE_USABLE_MARGIN,
                    guide_star_trade, latency_figures, trade_table, write_trade)

__all__ = ['ENGINES', 'REQUIREMENT_ARCSEC', 'RESULTS', 'ROLL_AXES', 'ROLL_BANDWIDTHS_HZ', 'ROLL_SCENARIOS', 'RUNS', 'TRADE_AXES', 'TRADE_MAGS', 'TRADE_MIN_SNR', 'TRADE_RATES_HZ', 'TRADE_SCENARIOS',
           'TRADE_USABLE_MARGIN', 'Axis', 'GraphRunner', 'Link', 'Point', 'SweepError', 'batches', 'check_graph',
           'focal_plane_size', 'guide_star_trade', 'latency_figures', 'load_done', 'parse_link', 'parse_set',
           'parse_values', 'plan', 'point_key', 'point_metrics', 'roll_actuator_bandwidth', 'roll_table', 'run_point', 'run_points', 'run_sweep', 'seeds_of',
           'summarise', 'tidy', 'trade_table', 'write_outputs', 'write_parquet', 'write_roll', 'write_trade']

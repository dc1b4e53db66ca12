"""Replay of recorded bags (issue 6).

Realtime replay, like ``ros2 bag play`` (also the node ``ros2 run fgs_nodes replay BAG ...``)::

    fgs replay runs/x/bag                                  # everything, recorded timing
    fgs replay BAG --topics /fgs/fsc1/centroid --rate 4    # one topic, 4x faster
    fgs replay BAG --exclude /clock --remap /fgs/fsc1/centroid:=/test/c1
    fgs replay BAG --start-offset 10 --loop --clock 100    # /clock from bag time at 100 Hz
    fgs replay BAG --start-paused                          # then call std_srvs/Trigger services
                                                           # /replay/resume, /pause, /toggle_paused, /step, /is_paused

Lockstep hardware-in-the-loop style run of the units under test (estimator and
FSM controller, live) on a recorded run's camera centroids::

    fgs hil runs/x/bag --replace fsc1,fsc2 --out runs/x_hil              # identical commands
    fgs hil runs/x/bag --replace fsc1,fsc2 --estimator multi --out runs/y  # rms / max / first divergence

Attitude replay (the plant driven by a recorded attitude series instead of the
synthetic modes): scenario ``disturbance.attitude_csv`` (format in
``core/attitude_series.py``; ``attitude_interpolation`` linear | cubic | previous),
or from a bag topic via ``fgs attitude-csv BAG --out att.csv``.

Reading and validating the bag (``open_bag``, ``select``, ``parse_remaps``,
``decoder``) is the bag layer's (:mod:`fgs_nodes.bag`, ROS-free). Modules:
``player`` (realtime replay, rclpy), ``hil`` (``fgs hil``: :func:`~.hil.run_hil`), ``hilplan``
(its per-step plan from the bag), ``hildriver`` (its driver node, rclpy), ``hilcompare`` (its
comparison with the recorded commands), ``attitude`` (bag topic -> CSV); the commands are in :mod:`fgs_nodes.cli.replay`.
"""
from __future__ import annotations

from ..bag import BagError


class ReplayError(BagError):
    """Bad replay or HIL input (an option, a unit, a recorded run unfit for it); the message says what.

    A :class:`~fgs_nodes.bag.BagError`, so one ``except BagError`` handles it and the bag
    layer's own errors (missing, truncated or corrupt bag, unknown topic, bad remap).
    """

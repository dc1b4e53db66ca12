"""The package's executables: name -> ``"module:function"``.

``setup.py`` installs each as a console script under ``<prefix>/lib/fgs_nodes/<name>`` (where ``ros2 run
fgs_nodes <name>`` finds it); the launcher's fork server (:mod:`fgs_nodes.graph.forkserver`) calls the same
function in a forked child (:mod:`fgs_nodes.forking`). Plain data: no imports.
"""

CONSOLE_SCRIPTS = {
    'fgs': 'fgs_nodes.cli:main',
    'fgs_probe': 'fgs_nodes.probe:main',
    # node-graph executables
    'disturbance': 'fgs_nodes.nodes.disturbance:main',
    'optics_plant': 'fgs_nodes.nodes.optics_plant:main',
    'fsc_camera': 'fgs_nodes.nodes.fsc_camera:main',
    'estimator': 'fgs_nodes.nodes.estimator:main',
    'gyro': 'fgs_nodes.nodes.gyro:main',
    'fsm_controller': 'fgs_nodes.nodes.fsm_controller:main',
    'roll_actuator': 'fgs_nodes.nodes.roll_actuator:main',
    'recorder': 'fgs_nodes.nodes.recorder:main',
    'lockstep_clock': 'fgs_nodes.nodes.lockstep_clock:main',
    'foxglove_bridge': 'fgs_nodes.nodes.foxglove_bridge:main',
    'composed': 'fgs_nodes.nodes.composed:main',
    'replay': 'fgs_nodes.cli.replay:node_main',
}

"""The ament layout real ROS tools rely on (`ros2 run fgs_nodes <exe>`):
AMENT_PREFIX_PATH resolves fgs_nodes and fgs_msgs, the console scripts are
executables under <prefix>/lib/fgs_nodes/, the index marker and package.xml
are installed, and the environment file works from a clean shell."""
import os
import subprocess
import sys

from conftest import REPO_ROOT, wait_for



def console_scripts():
    """Executable names declared in fgs_nodes/fgs_nodes/executables.py (what setup.py installs)."""
    from fgs_nodes.executables import CONSOLE_SCRIPTS
    return sorted(CONSOLE_SCRIPTS)


def test_console_scripts_resolve_to_callables():
    """Every declared executable's ``module:function`` imports and is callable (a renamed module fails here)."""
    import importlib
    from fgs_nodes.executables import CONSOLE_SCRIPTS
    for exe, target in CONSOLE_SCRIPTS.items():
        module, func = target.split(':')
        assert callable(getattr(importlib.import_module(module), func)), f'{exe} -> {target}'


def test_prefixes_resolve():
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    for pkg in ('fgs_nodes', 'fgs_msgs'):
        prefix = get_package_prefix(pkg)
        assert os.path.isfile(os.path.join(
            prefix, 'share', 'ament_index', 'resource_index', 'packages', pkg))
        assert os.path.isfile(os.path.join(get_package_share_directory(pkg), 'package.xml'))
    share = get_package_share_directory('fgs_msgs')
    for name in ('Centroid', 'Attitude', 'PlantTruth', 'Estimate', 'FsmCommand',
                 'FsmState', 'RollCommand', 'RollState', 'StepAck'):
        assert os.path.isfile(os.path.join(share, 'msg', name + '.msg')), name


def test_executables_under_lib_fgs_nodes():
    from ament_index_python.packages import get_package_prefix

    libdir = os.path.join(get_package_prefix('fgs_nodes'), 'lib', 'fgs_nodes')
    for exe in console_scripts():
        path = os.path.join(libdir, exe)
        assert os.path.isfile(path), f'{path} missing (rebuild: make setup)'
        assert os.access(path, os.X_OK), f'{path} not executable'
        with open(path, encoding='utf-8') as f:
            shebang = f.readline().strip()
        assert shebang.startswith('#!'), path
        interp = shebang[2:].split()[0]
        assert os.access(interp, os.X_OK), f'{path}: interpreter {interp} missing'


def test_probe_executable_runs(procs, ros_env):
    """Run the installed fgs_probe like `ros2 run` would, with --ros-args."""
    from ament_index_python.packages import get_package_prefix

    exe = os.path.join(get_package_prefix('fgs_nodes'), 'lib', 'fgs_nodes', 'fgs_probe')
    p = procs.start([exe, '--ros-args', '-p', 'topic:=fgs_probe_test'], env=ros_env,
                    name='fgs_probe')
    wait_for(lambda: p.popen.poll() is not None, 20.0, 'fgs_probe to exit')
    assert p.popen.returncode == 0, p.describe()
    assert 'published on /fgs_probe_test' in '\n'.join(p.stdout_lines()), p.describe()


def test_env_sh_from_clean_shell(tmp_path):
    """`source ros2_ws/env.sh` from another directory, with a minimal
    environment, gives python + rclpy + fgs_msgs + the ament index + bin/fgs."""
    script = (
        f'set -eu; cd {tmp_path}; . {REPO_ROOT}/ros2_ws/env.sh; '
        'test "$RMW_IMPLEMENTATION" = rmw_fastrtps_cpp; '
        'command -v fgs; '
        'python -c "import rclpy, fgs_msgs.msg, fgs_nodes; '
        'from ament_index_python.packages import get_package_prefix as g; '
        'print(g(\'fgs_nodes\')); print(g(\'fgs_msgs\')); '
        'rclpy.init(); n = rclpy.create_node(\'envcheck\'); '
        'n.create_publisher(fgs_msgs.msg.Centroid, \'c\', 1); print(\'OK\')"')
    env = {'PATH': '/usr/local/bin:/usr/bin:/bin', 'HOME': os.environ.get('HOME', '/tmp'),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    if os.environ.get('FGS_SYSTEM_ROS'):
        env['FGS_SYSTEM_ROS'] = os.environ['FGS_SYSTEM_ROS']
    r = subprocess.run(['bash', '-c', script], env=env, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.split()
    assert lines[-1] == 'OK'
    assert os.path.realpath(lines[0]) == os.path.realpath(os.path.join(REPO_ROOT, 'bin', 'fgs'))
    assert all(os.path.realpath(x).startswith(os.path.realpath(REPO_ROOT)) for x in lines[1:3]), lines


def test_python_sources_are_live():
    """--symlink-install: the imported fgs_nodes is the source tree itself, so
    edits to fgs_nodes/fgs_nodes/*.py need no rebuild."""
    import fgs_nodes

    src = os.path.realpath(os.path.join(REPO_ROOT, 'fgs_nodes', 'fgs_nodes'))
    assert os.path.realpath(os.path.dirname(fgs_nodes.__file__)) == src

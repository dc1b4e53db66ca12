"""fgs_nodes.core (the pure physics core) never imports rclpy or fgs_msgs:
(1) the import-linter contract in .importlinter, (2) importing every module of
fgs_nodes.core in a fresh interpreter loads neither. Both checkers are shown
to catch a violation on a throw-away package."""
import os
import shutil
import subprocess
import sys

import pytest

from conftest import HELPERS_DIR, REPO_ROOT

CHECK = os.path.join(HELPERS_DIR, 'check_core_imports.py')
FORBIDDEN = ['rclpy', 'fgs_msgs']


def _lint_imports():
    exe = shutil.which('lint-imports') or os.path.join(os.path.dirname(sys.executable),
                                                       'lint-imports')
    return exe


def _run(args, cwd, env=None):
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


def _core_dir():
    import fgs_nodes
    return os.path.join(os.path.dirname(fgs_nodes.__file__), 'core')


def test_core_package_exists():
    assert os.path.isfile(os.path.join(_core_dir(), '__init__.py')), \
        'fgs_nodes/fgs_nodes/core/ is missing'


def test_import_linter_contract():
    if not os.path.exists(_lint_imports()):
        pytest.fail('lint-imports (import-linter) not installed')
    r = _run([_lint_imports(), '--config', os.path.join(REPO_ROOT, '.importlinter'),
              '--no-cache'], cwd=REPO_ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert 'KEPT' in r.stdout and 'BROKEN' not in r.stdout, r.stdout


def test_importing_every_core_module_loads_no_ros():
    r = _run([sys.executable, CHECK, 'fgs_nodes.core', *FORBIDDEN], cwd=REPO_ROOT)
    assert 'IMPORTED fgs_nodes.core' in r.stdout, r.stdout + r.stderr
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.fixture
def bad_package(tmp_path):
    """fakepkg.core.leaky imports rclpy (indirectly, via fakepkg.core.helpers)."""
    root = tmp_path / 'fakepkg'
    (root / 'core').mkdir(parents=True)
    (root / '__init__.py').write_text('')
    (root / 'core' / '__init__.py').write_text('')
    (root / 'core' / 'clean.py').write_text('import math\n')
    (root / 'core' / 'helpers.py').write_text('import rclpy.qos\n')
    (root / 'core' / 'leaky.py').write_text('from . import helpers\n')
    return tmp_path


def test_checkers_catch_a_violation(bad_package):
    env = dict(os.environ)
    env['PYTHONPATH'] = f'{bad_package}{os.pathsep}{env.get("PYTHONPATH", "")}'
    r = _run([sys.executable, CHECK, 'fakepkg.core', *FORBIDDEN], cwd=bad_package, env=env)
    assert r.returncode == 1 and 'FORBIDDEN rclpy' in r.stdout, r.stdout + r.stderr

    cfg = bad_package / '.importlinter'
    cfg.write_text(open(os.path.join(REPO_ROOT, '.importlinter')).read()
                   .replace('fgs_nodes', 'fakepkg'))
    r = _run([_lint_imports(), '--config', str(cfg), '--no-cache'], cwd=bad_package, env=env)
    assert r.returncode != 0 and 'BROKEN' in r.stdout, r.stdout + r.stderr


def test_core_tests_run_without_ros():
    """tests/core needs no ROS at all: with rclpy and fgs_msgs made unimportable, it still passes."""
    code = ("import sys; sys.modules['rclpy'] = None; sys.modules['fgs_msgs'] = None; import pytest; "
            "sys.exit(pytest.main(['-q', '-p', 'no:cacheprovider', 'tests/core']))")
    p = _run([sys.executable, '-c', code], cwd=REPO_ROOT)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-2000:]
    assert ' passed' in p.stdout and 'error' not in p.stdout.lower().split('passed')[-1]

"""The package's import structure (.importlinter): the pure core and the outer
ROS-free layers (topics, bag I/O, evaluation, study, node starter) never import
rclpy or fgs_msgs, and the layers import only downwards (nothing imports the
CLI); inside fgs_nodes.core and fgs_nodes.bag the modules are layered too, and
no package has an import circle among its modules. Checked by import-linter on
the package and, for the ROS-free ones, by importing every module in a fresh
interpreter; each check is shown to catch a violation on a throw-away package
with the same layout."""
import configparser
import json
import os
import re
import shutil
import subprocess
import sys

import pytest

from conftest import HELPERS_DIR, REPO_ROOT

pytestmark = pytest.mark.background   # CPU only (import-linter, fresh interpreters, collections): at idle priority

CHECK = os.path.join(HELPERS_DIR, 'check_core_imports.py')
FORBIDDEN = ['rclpy', 'fgs_msgs']


def _lint_imports():
    exe = shutil.which('lint-imports') or os.path.join(os.path.dirname(sys.executable),
                                                       'lint-imports')
    return exe


def _run(args, cwd, env=None, timeout_s=1700):   # a hang guard: make test runs this file at idle CPU priority
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout_s)


ROS_FREE = ['fgs_nodes.core', 'fgs_nodes.topics', 'fgs_nodes.bag', 'fgs_nodes.cdr', 'fgs_nodes.evaluate', 'fgs_nodes.study',
            'fgs_nodes.graph', 'fgs_nodes.sweep', 'fgs_nodes.loop', 'fgs_nodes.cluster', 'fgs_nodes.trace']


def _contracts():
    cfg = configparser.ConfigParser()
    cfg.read(os.path.join(REPO_ROOT, '.importlinter'))
    return cfg


def _layer_modules(contract='layers'):
    """Modules named in a layers contract (siblings split on '|'), relative to its container."""
    layers = _contracts()[f'importlinter:contract:{contract}']['layers'].split()
    return [m for m in layers if m != '|']


def _inner_layers():
    """``{subpackage: (contract, its modules)}`` of the layers contracts inside a subpackage (``fgs_nodes.core``)."""
    cfg = _contracts()
    out = {}
    for section in cfg.sections():
        c = cfg[section]
        if c.get('type') == 'layers' and c['containers'].strip() != 'fgs_nodes':
            package = c['containers'].strip().removeprefix('fgs_nodes.')
            out[package] = (section.split(':')[-1], _layer_modules(section.split(':')[-1]))
    return out


def test_import_linter_contract():
    if not os.path.exists(_lint_imports()):
        pytest.fail('lint-imports (import-linter) not installed')
    r = _run([_lint_imports(), '--config', os.path.join(REPO_ROOT, '.importlinter'),
              '--no-cache'], cwd=REPO_ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert 'KEPT' in r.stdout and 'BROKEN' not in r.stdout, r.stdout


@pytest.mark.parametrize('package', ROS_FREE)
def test_importing_every_ros_free_module_loads_no_ros(package):
    r = _run([sys.executable, CHECK, package, *FORBIDDEN], cwd=REPO_ROOT)
    assert f'IMPORTED {package}' in r.stdout, r.stdout + r.stderr
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_contracts_cover_every_module():
    """Every top-level module of fgs_nodes is in a layer (or ignored by name): a new one cannot escape."""
    import pkgutil

    import fgs_nodes
    section = _contracts()['importlinter:contract:layers']
    ignored = section['exhaustive_ignores'].split()
    top = {m.name for m in pkgutil.iter_modules(fgs_nodes.__path__)}
    assert top == set(_layer_modules()) | set(ignored)
    ros_free = _contracts()['importlinter:contract:outer-layers-are-ros-free']['source_modules'].split()
    assert sorted(ros_free + ['fgs_nodes.core']) == sorted(ROS_FREE)


def test_the_inner_layers_cover_every_module_of_core_and_bag():
    """fgs_nodes.core and fgs_nodes.bag have their own layers, exhaustive: every module is in one, once."""
    import importlib
    import pkgutil
    inner = _inner_layers()
    assert set(inner) == {'core', 'bag'}
    for package, (contract, modules) in inner.items():
        assert _contracts()[f'importlinter:contract:{contract}']['exhaustive'] == 'true'
        pkg = importlib.import_module(f'fgs_nodes.{package}')
        assert sorted(modules) == sorted(m.name for m in pkgutil.iter_modules(pkg.__path__)), package


@pytest.fixture
def fake_package(tmp_path):
    """fakepkg: every top-level module of the layers contract as a package, importing nothing (core and bag
    with the modules their own layers name, the others with one module)."""
    root = tmp_path / 'fakepkg'
    root.mkdir()
    (root / '__init__.py').write_text('')
    inner = _inner_layers()
    for m in _layer_modules() + _contracts()['importlinter:contract:layers']['exhaustive_ignores'].split():
        (root / m).mkdir()
        (root / m / '__init__.py').write_text('')
        for sub in (inner[m][1] if m in inner else ['clean']):
            (root / m / f'{sub}.py').write_text('import math\n')
    cfg = tmp_path / '.importlinter'
    cfg.write_text(open(os.path.join(REPO_ROOT, '.importlinter')).read().replace('fgs_nodes', 'fakepkg'))
    env = dict(os.environ)
    env['PYTHONPATH'] = f'{tmp_path}{os.pathsep}{env.get("PYTHONPATH", "")}'
    return tmp_path, cfg, env


def _lint(cfg, cwd, env):
    return _run([_lint_imports(), '--config', str(cfg), '--no-cache'], cwd=cwd, env=env)


def _contract_count():
    return sum(1 for s in _contracts().sections() if s.startswith('importlinter:contract:'))


def test_the_fake_package_passes_as_is(fake_package):
    root, cfg, env = fake_package
    r = _lint(cfg, root, env)
    assert r.returncode == 0 and 'BROKEN' not in r.stdout, r.stdout + r.stderr
    assert f'Contracts: {_contract_count()} kept, 0 broken.' in r.stdout, r.stdout


def _inject(root, where: str, line: str) -> None:
    """Add ``line`` to fakepkg: ``pkg/mod`` appends it to that module, ``pkg`` writes it to a new ``pkg/leaky.py``
    (only in a package without its own exhaustive layers, where a new module is itself a violation)."""
    pkg, _, mod = where.partition('/')
    path = root / 'fakepkg' / pkg / f'{mod or "leaky"}.py'
    assert path.exists() == bool(mod), path
    with open(path, 'a') as f:
        f.write(line + '\n')


# (module that gets the bad import, what it imports, the contract that must break)
VIOLATIONS = [
    ('core/engine', 'import rclpy.qos', 'fakepkg.core never imports rclpy'),
    ('core/params', 'from .. import topics', 'fakepkg.core is not allowed to import fakepkg.topics'),
    ('bag/arrays', 'from .. import evaluate', 'fakepkg.bag is not allowed to import fakepkg.evaluate'),
    ('evaluate', 'import rclpy', 'never import rclpy or fgs_msgs BROKEN'),
    ('graph', 'import fgs_msgs.msg', 'never import rclpy or fgs_msgs BROKEN'),
    ('graph', 'from .. import cli', 'fakepkg.graph is not allowed to import fakepkg.cli'),
    ('nodes', 'from .. import replay', 'fakepkg.nodes is not allowed to import fakepkg.replay'),
    ('topics', 'from .. import qos', 'fakepkg.topics is not allowed to import fakepkg.qos'),
    # inside the core: the two edges that closed its circle, a sibling import, one skipping layers
    ('core/checks', 'from . import model', 'fakepkg.core.checks is not allowed to import fakepkg.core.model'),
    ('core/gyro', 'from .model import disturbance_modes', 'fakepkg.core.gyro is not allowed to import '
                                                          'fakepkg.core.model'),
    ('core/camera', 'from . import gyro', 'fakepkg.core.camera is not allowed to import fakepkg.core.gyro'),
    ('core/timebase', 'from .scenario import Scenario', 'fakepkg.core.timebase is not allowed to import '
                                                        'fakepkg.core.scenario'),
    # inside the bag layer: metadata back to recovery (the old circle), recovery up to the reader, siblings
    ('bag/metadata', 'from .recover import recover', 'fakepkg.bag.metadata is not allowed to import '
                                                     'fakepkg.bag.recover'),
    ('bag/recover', 'from .read import messages', 'fakepkg.bag.recover is not allowed to import fakepkg.bag.read'),
    ('bag/read', 'from . import write', 'fakepkg.bag.read is not allowed to import fakepkg.bag.write'),
]


@pytest.mark.parametrize('module,line,expected', VIOLATIONS, ids=[f'{m}:{l}' for m, l, _ in VIOLATIONS])
def test_import_linter_catches_each_violation(fake_package, module, line, expected):
    """Each injected import breaks its contract, and only that one."""
    root, cfg, env = fake_package
    _inject(root, module, line)
    r = _lint(cfg, root, env)
    out = ' '.join(r.stdout.split())
    assert r.returncode != 0 and 'BROKEN' in r.stdout and expected in out, r.stdout + r.stderr
    assert f'Contracts: {_contract_count() - 1} kept, 1 broken.' in r.stdout, r.stdout


@pytest.mark.parametrize('package', sorted(_inner_layers()))
def test_a_module_left_out_of_the_inner_layers_breaks_them(fake_package, package):
    """A new module in core or bag must be placed in a layer (exhaustive)."""
    root, cfg, env = fake_package
    _inject(root, package, 'import math')
    r = _lint(cfg, root, env)
    out = ' '.join(r.stdout.split())
    assert r.returncode != 0 and f'not listed as layers: - fakepkg.{package}.leaky' in out, r.stdout + r.stderr
    assert f'Contracts: {_contract_count() - 1} kept, 1 broken.' in r.stdout, r.stdout


@pytest.mark.parametrize('package', ['graph', 'nodes/inner'])
def test_an_import_circle_inside_any_package_breaks_the_acyclic_contract(fake_package, package):
    """Two modules importing each other, in a package without layers of its own (and one level deeper)."""
    root, cfg, env = fake_package
    d = root / 'fakepkg' / package
    d.mkdir(exist_ok=True)
    (d / '__init__.py').touch()
    (d / 'one.py').write_text('from . import two\n')
    (d / 'two.py').write_text('from . import one\n')
    r = _lint(cfg, root, env)
    out = ' '.join(r.stdout.split())
    name = 'fakepkg.' + package.replace('/', '.')
    assert r.returncode != 0 and f'No cycles are allowed in {name}.' in out, r.stdout + r.stderr
    assert f'Contracts: {_contract_count() - 1} kept, 1 broken.' in r.stdout, r.stdout


def test_the_runtime_check_catches_an_indirect_ros_import(fake_package):
    root, _cfg, env = fake_package
    (root / 'fakepkg' / 'core' / 'helpers.py').write_text('import rclpy.qos\n')
    (root / 'fakepkg' / 'core' / 'leaky.py').write_text('from . import helpers\n')
    env['PYTHONPATH'] = f'{root}{os.pathsep}{env["PYTHONPATH"]}'
    r = _run([sys.executable, CHECK, 'fakepkg.core', *FORBIDDEN], cwd=root, env=env)
    assert r.returncode == 1 and 'FORBIDDEN rclpy' in r.stdout, r.stdout + r.stderr


@pytest.mark.timeout(1800)   # a hang guard: make test runs it at idle CPU priority
def test_core_tests_run_without_ros():
    """tests/core needs no ROS at all: with rclpy and fgs_msgs made unimportable, it still passes. This is where a
    session that selects this test runs tests/core (tests/conftest.py deselects its items from the session: the
    same tests, run once, in the stricter place)."""
    code = ("import sys; sys.modules['rclpy'] = None; sys.modules['fgs_msgs'] = None; import pytest; "
            "sys.exit(pytest.main(['-q', '-p', 'no:cacheprovider', '-rfE', '--tb=short', 'tests/core']))")
    p = _run([sys.executable, '-c', code], cwd=REPO_ROOT, timeout_s=1700)
    assert p.returncode == 0, p.stdout[-8000:] + p.stderr[-2000:]
    tail = p.stdout.strip().splitlines()[-1]
    assert re.fullmatch(r'=* ?\d+ passed(, \d+ warnings?)? in [\d.]+s( \([\d:]+\))? ?=*', tail), p.stdout[-3000:]
    print(f'tests/core without ROS: {tail}', file=sys.__stderr__)


#: the collections :func:`test_tests_core_runs_once_either_here_or_without_ros` checks: pytest's arguments, and
#: whether tests/core's items are then in the session (False: the ROS-free run is instead; None: neither)
COLLECTIONS = {
    'with-the-ros-free-run': (['tests/core', 'tests/test_import_layers.py'], False),  # the ROS-free run runs tests/core
    'k-gate': (['tests/core', 'tests/test_import_layers.py', '-k', 'gate'], True),  # -k leaves it out: the gate tests
    'core-file': (['tests/core/test_core_gate.py'], True),
    'not-background': (['tests/core', 'tests/test_import_layers.py', 'tests/test_cdr.py', '-m', 'not realtime and not background'],
                       None),   # make test's parallel part: test_cdr's items only
    'background': (['tests/core', 'tests/test_import_layers.py', '-m', 'background'], False),   # make test's idle part
}
#: one interpreter collects each in turn (pytest.main once per collection; the imports are paid once)
COLLECT = """
import contextlib, io, json, sys
import pytest
out = {}
for key, args in json.loads(sys.argv[1]).items():
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = pytest.main(['--collect-only', '-q', '-s', '-p', 'no:cacheprovider', *args])
    out[key] = [int(rc), buf.getvalue()]
print(json.dumps(out))
"""


@pytest.fixture(scope='module')
def collections():
    p = _run([sys.executable, '-c', COLLECT, json.dumps({k: a for k, (a, _) in COLLECTIONS.items()})], cwd=REPO_ROOT,
             timeout_s=1700)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize('key', list(COLLECTIONS))
def test_tests_core_runs_once_either_here_or_without_ros(collections, key):
    """tests/conftest.py: a session runs tests/core's items itself exactly when the ROS-free run is not in it
    (``make test`` collects all of tests/, of which these two are what the hook looks at); make test's first
    part has neither (its background part runs the ROS-free run)."""
    core_here = COLLECTIONS[key][1]
    rc, stdout = collections[key]
    assert rc == 0, stdout[-3000:]
    ids = [line for line in stdout.splitlines() if '::' in line]
    core = [i for i in ids if i.startswith('tests/core/')]
    ros_free = 'tests/test_import_layers.py::test_core_tests_run_without_ros' in ids
    if core_here is None:
        assert not core and not ros_free and ids, ids[:5]
        return
    assert ros_free != core_here, ids[:5]
    assert bool(core) == core_here, (len(core), ids[:5])
    if core_here:
        assert all('gate' in i for i in core) and len(core) >= 10, core[:5]

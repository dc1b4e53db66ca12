"""ament_python package fgs_nodes.

Executables: add new nodes to CONSOLE_SCRIPTS in fgs_nodes/executables.py (one line each). They are
installed to <prefix>/lib/fgs_nodes/<name>, where `ros2 run fgs_nodes <name>`
(full ROS install) and the project's own launcher find them.
"""
import os
import runpy
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'fgs_nodes'

# executable name -> "module:function": fgs_nodes/executables.py (read here without importing the package)
CONSOLE_SCRIPTS = runpy.run_path(os.path.join(os.path.dirname(os.path.abspath(__file__)), PACKAGE,
                                              'executables.py'))['CONSOLE_SCRIPTS']


def _data_files():
    files = [
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
    ]
    here = os.path.dirname(os.path.abspath(__file__))
    for sub in ('launch', 'config'):
        found = sorted(
            os.path.relpath(p, here)
            for p in glob(os.path.join(here, sub, '**', '*'), recursive=True)
            if os.path.isfile(p)
        )
        by_dir = {}
        for rel in found:
            by_dir.setdefault(os.path.dirname(rel), []).append(rel)
        for d, fl in sorted(by_dir.items()):
            files.append((os.path.join('share', PACKAGE, d), fl))
    return files


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=_data_files(),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FGS emulator maintainers',
    maintainer_email='maintainers@fgs-emulator.org',
    description='Fine-guidance emulator node graph, physics core and CLI',
    license='MIT',
    entry_points={
        'console_scripts': [f'{k} = {v}' for k, v in CONSOLE_SCRIPTS.items()],
    },
)

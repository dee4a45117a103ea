"""Packaging of mgaxos_trajectory: an ament_python package that also installs with plain pip.

Under colcon (ROS 2 Jazzy) this is built as ament_python; elsewhere
``pip install -e src/mgaxos_trajectory`` works without ROS. The version comes from package.xml
(one source of truth).

Besides its own files it installs the launch files and the repository's ``config/*.yaml`` and
``config/*.xml`` (parameters, Cyclone DDS loopback profile) into
``share/mgaxos_trajectory/{launch,config}``.

It needs the sibling packages mgaxos_kinematics and mgaxos_servo_sim at run time. They are not
on PyPI, so they are not listed in ``install_requires``: colcon orders them through package.xml,
and scripts/simulate.sh and scripts/test.sh pip-install all three, siblings first.
"""

import os
import xml.etree.ElementTree as ET
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'mgaxos_trajectory'
# realpath: colcon --symlink-install runs a symlink of this file from the build directory.
HERE = os.path.dirname(os.path.realpath(__file__))
REPO_CONFIG = os.path.join(HERE, '..', '..', 'config')


def _src(*parts):
    """Path of a file of this package, relative to the cwd setuptools runs in (colcon or pip)."""
    return os.path.relpath(os.path.join(HERE, *parts))


def _glob(*patterns):
    """Sorted files matching absolute glob patterns, relative to the cwd setuptools runs in."""
    found = set()
    for pattern in patterns:
        found.update(p for p in glob(pattern) if os.path.isfile(p))
    return sorted(os.path.relpath(p) for p in found)


VERSION = ET.parse(os.path.join(HERE, 'package.xml')).getroot().findtext('version').strip()

data_files = [
    ('share/ament_index/resource_index/packages', [_src('resource', PACKAGE)]),
    ('share/' + PACKAGE, [_src('package.xml')]),
]
for target, files in (
    ('share/' + PACKAGE + '/launch', _glob(os.path.join(HERE, 'launch', '*.launch.py'))),
    (
        'share/' + PACKAGE + '/config',
        _glob(os.path.join(REPO_CONFIG, '*.yaml'), os.path.join(REPO_CONFIG, '*.xml')),
    ),
):
    if files:
        data_files.append((target, files))
# the console's page, and three.js from its npm package when `npm ci` was run in web/ first
# (docs/console.md; node_modules is not in git)
WEB = os.path.join(HERE, 'web')
THREE = os.path.join(WEB, 'node_modules', 'three')
for target, patterns in (
    ('web', ['*.html', '*.js', '*.css']),
    ('web/node_modules/three', ['package.json', 'LICENSE']),
    ('web/node_modules/three/build', ['build/three.module.js', 'build/three.core.js']),
    ('web/node_modules/three/examples/jsm/controls', ['examples/jsm/controls/OrbitControls.js']),
):
    root = WEB if target == 'web' else THREE
    files = _glob(*(os.path.join(root, p) for p in patterns))
    if files:
        data_files.append(('share/' + PACKAGE + '/' + target, files))

setup(
    name=PACKAGE,
    version=VERSION,
    description='Task-space trajectory generator and paper simulations for the MGA Exoskeleton',
    license='Apache-2.0',
    python_requires='>=3.10',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=data_files,
    install_requires=['numpy>=1.24', 'pyyaml', 'matplotlib', 'rosbags'],
    # console: the operator console's web server (rosdep key python3-aiohttp under ROS)
    extras_require={'test': ['pytest', 'hypothesis', 'aiohttp>=3.8'], 'console': ['aiohttp>=3.8']},
    zip_safe=True,
    entry_points={
        'console_scripts': [
            # through a launcher that says "ROS 2 Jazzy is not sourced" instead of a traceback
            'trajectory_generator_node = mgaxos_trajectory._entry:main',
            'teleop_node = mgaxos_trajectory._entry:teleop_main',
            'console_node = mgaxos_trajectory.ros.console_node:main',
            'mgaxos-sim = mgaxos_trajectory.sim.simulate:main',
        ],
    },
)

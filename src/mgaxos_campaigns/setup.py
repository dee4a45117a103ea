"""Packaging of mgaxos_campaigns: an ament_python package that also installs with plain pip.

Under colcon (ROS 2 Jazzy) this is built as ament_python; elsewhere
``pip install -e src/mgaxos_campaigns`` works without ROS (the library campaign,
``mgaxos-campaign``). The version comes from package.xml (one source of truth). Only the
modules in ``mgaxos_campaigns/ros/`` need ROS 2.

It needs the product packages mgaxos_kinematics, mgaxos_servo_sim and mgaxos_trajectory at run
time. They are not on PyPI, so they are not listed in ``install_requires``: colcon orders them
through package.xml, and scripts/test.sh and scripts/simulate.sh pip-install them first.
"""

import os
import xml.etree.ElementTree as ET

from setuptools import find_packages, setup

PACKAGE = 'mgaxos_campaigns'
# realpath: colcon --symlink-install runs a symlink of this file from the build directory.
HERE = os.path.dirname(os.path.realpath(__file__))


def _src(*parts):
    """Path of a file of this package, relative to the cwd setuptools runs in (colcon or pip)."""
    return os.path.relpath(os.path.join(HERE, *parts))


VERSION = ET.parse(os.path.join(HERE, 'package.xml')).getroot().findtext('version').strip()

setup(
    name=PACKAGE,
    version=VERSION,
    description='Reliability campaigns, cycle profile and test rigs of the MGA Exoskeleton stack',
    license='Apache-2.0',
    python_requires='>=3.10',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [_src('resource', PACKAGE)]),
        ('share/' + PACKAGE, [_src('package.xml')]),
    ],
    install_requires=['numpy>=1.24', 'pyyaml'],
    extras_require={'test': ['pytest', 'hypothesis']},
    zip_safe=True,
    entry_points={
        'console_scripts': [
            'mgaxos-campaign = mgaxos_campaigns.library:main',
        ],
    },
)

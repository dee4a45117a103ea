"""Packaging of mgaxos_kinematics: an ament_python package that also installs with plain pip.

Under colcon (ROS 2 Jazzy) this is built as ament_python; elsewhere
``pip install -e src/mgaxos_kinematics`` works without ROS. The version comes from package.xml
(one source of truth). The library itself imports no rclpy; only ``tpik_node`` needs ROS 2.
"""

import os
import xml.etree.ElementTree as ET

from setuptools import find_packages, setup

PACKAGE = 'mgaxos_kinematics'
# realpath: colcon --symlink-install runs a symlink of this file from the build directory.
HERE = os.path.dirname(os.path.realpath(__file__))


def _src(*parts):
    """Path of a file of this package, relative to the cwd setuptools runs in (colcon or pip)."""
    return os.path.relpath(os.path.join(HERE, *parts))


VERSION = ET.parse(os.path.join(HERE, 'package.xml')).getroot().findtext('version').strip()

setup(
    name=PACKAGE,
    version=VERSION,
    description='Kinematic model and task-priority inverse kinematics of the MGA Exoskeleton',
    license='Apache-2.0',
    python_requires='>=3.10',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [_src('resource', PACKAGE)]),
        ('share/' + PACKAGE, [_src('package.xml')]),
    ],
    install_requires=['numpy>=1.24', 'pyyaml'],
    # 'fast': compiled kernels for the control step (optional; the numpy code is the fallback)
    extras_require={'test': ['pytest', 'hypothesis'], 'fast': ['numba>=0.59']},
    zip_safe=True,
    entry_points={
        'console_scripts': [
            # through a launcher that says "ROS 2 Jazzy is not sourced" instead of a traceback
            'tpik_node = mgaxos_kinematics._entry:main',
            'mgaxos-urdf = mgaxos_kinematics.urdf:main',
        ],
    },
)

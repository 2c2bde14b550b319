"""Packaging for softarm_model (ament_python; also plain pip)."""
from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'softarm_model'
share = os.path.join('share', package_name)


def _tree(source):
    """Return data_files entries installing every file under ``source`` to share/."""
    entries = {}
    for path in sorted(glob(os.path.join(source, '**', '*'), recursive=True)):
        if os.path.isfile(path):
            entries.setdefault(os.path.join(share, os.path.dirname(path)), []).append(path)
    return sorted(entries.items())


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        (share, ['package.xml', 'README.md', 'LICENSE', 'CHANGELOG.rst']),
        *_tree('config'), *_tree('bags'), *_tree('docs'), *_tree('launch'), *_tree('rviz'),
        *_tree('foxglove'),
    ],
    python_requires='>=3.11',
    # Names only; requirements.txt pins them. A ROS workspace gets the same through
    # package.xml (rosdep), except mcap, zstandard and lz4 (pip, see README).
    install_requires=[
        'setuptools',
        'numpy', 'scipy', 'numba', 'PyYAML', 'matplotlib', 'tqdm',
        'mcap', 'zstandard', 'lz4',
        'ros-jazzy-rclpy[fastrtps]', 'ros-jazzy-common-interfaces',
        'ros-jazzy-ament-index-python',
    ],
    zip_safe=True,
    maintainer='softarm_model project',
    maintainer_email='maintainers@softarm-model.invalid',    # placeholder: README, Metadata
    description='Large-strain continuum model of a tendon-driven soft arm.',
    license='Apache-2.0',
    extras_require={'test': ['pytest', 'hypothesis']},  # colcon test runs pytest when set
    entry_points={
        'console_scripts': [
            'shape_node = softarm_model.ros.node:main',
            'softarm = softarm_model.cli:main',
        ],
    },
)

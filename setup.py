"""Packaging for softarm_model (ament_python)."""
from glob import glob

from setuptools import find_packages, setup

package_name = 'softarm_model'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='softarm_model developers',
    maintainer_email='softarm@example.com',
    description='Large-strain continuum model of a tendon-driven soft arm.',
    license='Apache-2.0',
    tests_require=['pytest', 'hypothesis'],
    entry_points={
        'console_scripts': [
            'shape_node = softarm_model.ros.node:main',
            'softarm = softarm_model.cli:main',
        ],
    },
)

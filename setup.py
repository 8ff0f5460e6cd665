"""ament_python package puma_osc (colcon build on ROS 2 Jazzy; pip install . elsewhere)."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'puma_osc'


def share(subdir: str, pattern: str):
    files = sorted(glob(os.path.join(subdir, pattern)))
    return (os.path.join('share', package_name, subdir), files)


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['puma_osc', 'puma_osc.*', 'sim_bridge', 'sim_bridge.*']),
    package_data={'puma_osc': ['urdf/*.urdf']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        share('config', '*.yaml'),
        share('config', '*.xml'),
        share('config/experiments', '*.yaml'),
        share('config/scenarios', '*.yaml'),
        share('launch', '*.launch.py'),
        ('share/' + package_name + '/urdf', ['puma_osc/urdf/puma560.urdf']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='puma_osc developers',
    maintainer_email='puma_osc@example.com',
    description='Robust goal-positioned operational-space control of a simulated PUMA 560.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'sim = sim_bridge.sim_node:main',
            'parameter = puma_osc.nodes.parameter:main',
            'servo = puma_osc.nodes.servo:main',
            'goal = puma_osc.nodes.goal:main',
            'record = puma_osc.nodes.record:main',
            'analyze = puma_osc.analysis.analyze:main',
            'model = puma_osc.experiment.model_cli:main',
            'bringup = puma_osc.experiment.bringup:main',
            'bounds = puma_osc.studies.robustness.bounds_cli:main',
        ],
    },
)

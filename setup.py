"""ament_python build of crash_analysis; the version must match package.xml."""

from glob import glob

from setuptools import find_packages, setup


PACKAGE_NAME = 'crash_analysis'

setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE_NAME, f'{PACKAGE_NAME}.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE_NAME}']),
        (f'share/{PACKAGE_NAME}', ['package.xml']),
        (f'share/{PACKAGE_NAME}/config', glob('config/*.yaml')),
        (f'share/{PACKAGE_NAME}/scenarios', glob('scenarios/*.yaml')),
        (f'share/{PACKAGE_NAME}/launch', glob('launch/*.launch.*')),
    ],
    package_data={PACKAGE_NAME: ['py.typed']},
    # The Python dependencies; the ROS ones (rclpy, the message packages) are in package.xml.
    install_requires=[
        'setuptools',
        'numpy',
        'pyyaml',
        'mcap',
        'mcap-ros2-support',
        'rerun-sdk',
        'scipy',
        'matplotlib',
        'tqdm',
    ],
    # batch: Ray for `batch resolve` and `reconstruct --address` (docs/batch.md); Parquet tables.
    extras_require={
        'test': ['pytest', 'hypothesis', 'psutil', 'pyarrow'],
        'batch': ['ray[data,client]', 'pyarrow'],
    },
    tests_require=['pytest'],
    zip_safe=True,
    maintainer='crash_analysis developers',
    maintainer_email='crash-analysis@users.noreply.github.com',
    description='Live planar impact analysis on a ROS 2 graph, recorded to MCAP, shown in Rerun.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            f'solver = {PACKAGE_NAME}.nodes.solver:main',
            f'solver_managed = {PACKAGE_NAME}.nodes.solver_managed:main',
            f'scenario = {PACKAGE_NAME}.nodes.scenario_player:main',
            f'recorder = {PACKAGE_NAME}.nodes.recorder:main',
            f'replay = {PACKAGE_NAME}.nodes.replay:main',
        ],
    },
)

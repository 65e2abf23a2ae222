import re
from pathlib import Path

from setuptools import setup

PACKAGE = 'quad_bringup'
# One source of truth for the version: package.xml.
VERSION = re.search(r'<version>([^<]+)</version>',
                    (Path(__file__).parent / 'package.xml').read_text()).group(1)

setup(
    name=PACKAGE,
    version=VERSION,
    packages=[PACKAGE] + [f'{PACKAGE}.{sub}' for sub in
                              ('cli', 'config', 'engine', 'evaluate', 'launch', 'record',
                               'record.bag')],
    package_data={PACKAGE: ['data/*'], f'{PACKAGE}.config': ['*.yaml']},  # configs, shipped weights
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    extras_require={'pandas': ['pandas']},     # the Python API's to_pandas() (docs/api.md)
    zip_safe=False,
    maintainer='quadsitl developers',
    maintainer_email='quadsitl@example.org',
    description='Launcher, recorder, scoring, run configurations and the quad command.',
    license='Apache-2.0',
    entry_points={'console_scripts': [
        'quad = quad_bringup.cli:main',
        'recorder_node = quad_bringup.record.recorder_node:main',
        'player_node = quad_bringup.record.player_node:main',
        'container_node = quad_bringup.launch.container:main',
    ]},
)

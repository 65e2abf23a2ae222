import re
from pathlib import Path

from setuptools import setup

PACKAGE = 'quad_observers'
# One source of truth for the version: package.xml.
VERSION = re.search(r'<version>([^<]+)</version>',
                    (Path(__file__).parent / 'package.xml').read_text()).group(1)

setup(
    name=PACKAGE,
    version=VERSION,
    packages=[PACKAGE],
    package_data={PACKAGE: ['config/*.yaml', 'data/*']},  # configs, shipped weights
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='quadsitl developers',
    maintainer_email='quadsitl@example.org',
    description='State observers on a plain-Python interface (SMO, truth oracle, ...) and the generic observer node that hosts any of them.',
    license='Apache-2.0',
    entry_points={'console_scripts': ['observer_node = quad_observers.node:main']},
)

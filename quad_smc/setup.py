import re
from pathlib import Path

from setuptools import setup

PACKAGE = 'quad_smc'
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
    description='Sliding mode controller (eq. 30-36) with x-y outer loop and the reference trajectory; and its ROS 2 node.',
    license='Apache-2.0',
    entry_points={'console_scripts': ['controller_node = quad_smc.node:main']},
)

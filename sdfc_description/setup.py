import os
from glob import glob

from setuptools import setup

package_name = 'sdfc_description'


def tree(folder):
    """data_files entries that install folder/** under share/<package>/folder."""
    out = []
    for d, _, files in os.walk(folder):
        if files:
            out.append((os.path.join('share', package_name, d), [os.path.join(d, f) for f in files]))
    return out


setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml'] + glob('README.md')),
    ] + tree('urdf') + tree('mjcf') + tree('config'),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='sdfc developers',
    maintainer_email='sdfc@example.org',
    description='URDF, MJCF and the SDFC paper tables (as YAML) for the 7-axis Hall-sensored arm',
    license='Apache-2.0',
)

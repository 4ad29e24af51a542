"""ament_python setup for rfpt_testbench (``ros2 run rfpt_testbench <exe>`` on a full install)."""
import pathlib
import runpy
from glob import glob

from setuptools import setup

PACKAGE = 'rfpt_testbench'

# The executables and packages are declared once, in rfpt_common/packaging.py (read, not imported:
# building must not import the package).
_LAYOUT = runpy.run_path(str(pathlib.Path(__file__).resolve().parent / 'rfpt_common' / 'packaging.py'))
EXECUTABLES = _LAYOUT['EXECUTABLES']

console_scripts = []
for name, target in EXECUTABLES.items():
    console_scripts.append(f'{name} = {target}')
    console_scripts.append(f'rfpt-{name} = {target}')

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=list(_LAYOUT['PYTHON_PACKAGES']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml', 'LICENSE']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='rfpt developers',
    maintainer_email='dev@rfpt.local',
    description='RFPT adaptive control DC-motor testbench with Hammerstein/RLS virtual response forecast',
    license='Apache-2.0',
    entry_points={'console_scripts': console_scripts},
)

"""ament_python setup for rfpt_testbench (``ros2 run rfpt_testbench <exe>`` on a full install)."""
from glob import glob

from setuptools import setup

PACKAGE = 'rfpt_testbench'

# (ros2 run name, module:function). Every executable gets an ament name (for ``ros2 run``) and an
# ``rfpt-`` console name (for the venv, where ros2cli is not installable).
EXECUTABLES = {
    'experiment': 'rfpt_sim.experiment:main',
}

console_scripts = []
for name, target in EXECUTABLES.items():
    console_scripts.append(f'{name} = {target}')
    console_scripts.append(f'rfpt-{name} = {target}')

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=['rfpt_controller', 'rfpt_sim', 'rfpt_bridge', 'rfpt_record'],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='rfpt developers',
    maintainer_email='dev@rfpt.local',
    description='RFPT adaptive control DC-motor testbench with Hammerstein/RLS virtual response forecast',
    license='Apache-2.0',
    entry_points={'console_scripts': console_scripts},
)

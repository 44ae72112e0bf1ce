from glob import glob

from setuptools import find_packages, setup

package_name = 'pneu_plant_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='pneu-servo developers',
    maintainer_email='pneu-servo@example.com',
    description=('Nonlinear pneumatic servo actuator model (paper eqs 1-6), its '
                 'linearization (eqs 7-12), and the plant_sim node.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'plant_sim = pneu_plant_sim.entry:plant_sim',
        ],
    },
)

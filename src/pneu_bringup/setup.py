from glob import glob

from setuptools import find_packages, setup

package_name = 'pneu_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/security', glob('security/*.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='pneu-servo developers',
    maintainer_email='pneu-servo@example.com',
    description=('Bring-up of a simulated pneu-servo axis (plant_sim + controller): the '
                 'sim_axis supervisor or composed process, and the sim_axis launch file.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'sim_axis = pneu_bringup.entry:sim_axis',
        ],
    },
)

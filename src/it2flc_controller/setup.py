from glob import glob

from setuptools import find_packages, setup

package_name = 'it2flc_controller'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='pneu-servo developers',
    maintainer_email='pneu-servo@example.com',
    description=('Interval type-2 fuzzy logic library (Gaussian IT2 sets, Karnik-Mendel type '
                 'reduction, TSK) and the PD-like IT2-FLC controller node.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'controller = it2flc_controller.entry:controller',
        ],
    },
)

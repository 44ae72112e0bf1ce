from setuptools import find_packages, setup

package_name = 'pneu_util'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='pneu-servo developers',
    maintainer_email='pneu-servo@example.com',
    description=('ROS plumbing shared by the pneu-servo node shells: signal-safe start-up, '
                 'spinning and shutdown, stamp conversions.'),
    license='Apache-2.0',
    tests_require=['pytest'],
)

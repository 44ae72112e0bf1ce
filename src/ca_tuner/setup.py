from glob import glob

from setuptools import find_packages, setup

package_name = 'ca_tuner'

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
    description=('Cultural algorithm tuner, metrics and cost functions, bag scoring and replay, '
                 'offline and online tuning of the IT2-FLC.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'tuner = ca_tuner.entry:tuner',
            'tune_offline = ca_tuner.cli.tune_offline:main',
            'score_bag = ca_tuner.cli.score_bag:main',
            'replay_bag = ca_tuner.entry:replay_bag',
            'evaluate = ca_tuner.cli.evaluate:main',
        ],
    },
)

from setuptools import find_packages, setup

package_name = "scara_cell"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="SCARA cell maintainers",
    maintainer_email="scara-cell@example.com",
    description="The ROS 2 cell: controller, coordinator and replay nodes, the launcher, bags",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            'controller = scara_cell.controller_node:main',
            'coordinator = scara_cell.coordinator_node:main',
            'replay = scara_cell.replay_node:main',
            'single_process_cell = scara_cell.single_process:main',
        ],
    },
)

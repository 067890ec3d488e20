import glob
import os

from setuptools import find_packages, setup

package_name = "scara_common"
here = os.path.dirname(os.path.realpath(__file__))
# The cell's parameter files live in the repository's params/ (one source for the nodes, the
# batch engine and the scripts); installed to share/scara_common/params.
# (colcon needs them relative to the package: scripts/build_ws.sh builds from the real src/)
params = sorted(os.path.relpath(p, here) for p in glob.glob(
    os.path.join(os.path.dirname(os.path.dirname(here)), "params", "*.yaml")))

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["fastdds_cell.xml", "fastdds_cell_network.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/params", params),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="SCARA cell maintainers",
    maintainer_email="scara-cell@example.com",
    description="Shared base of the SCARA cell: configuration, parameter files, ROS adapters",
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)

from setuptools import find_packages, setup

package_name = "scara_control"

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
    description="ROS-free control laws (fuzzy adaptive ILC and baselines), batch engine, metrics",
    license="Apache-2.0",
    entry_points={
        # the built-in control laws, found as any plug-in (scara_control/law_api.py)
        "scara.laws": [
            "feedforward_pd = scara_control.laws.feedforward_pd:SPEC",
            "d_ilc = scara_control.laws.d_ilc:SPEC",
            "pd_ilc = scara_control.laws.pd_ilc:SPEC",
            "ocl_pd_ilc = scara_control.laws.ocl_pd_ilc:SPEC",
            "noilc = scara_control.laws.noilc:SPEC",
            "fuzzy_adaptive_ilc = scara_control.laws.fuzzy_adaptive_ilc:SPEC",
        ],
    },
)

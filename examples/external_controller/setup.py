"""ament_python package of the example external controller: `ros2 run` finds its console
script in <prefix>/lib/scara_external_example/ (setup.cfg)."""
from setuptools import setup

PKG = "scara_external_example"
setup(
    name=PKG,
    version="0.1.0",
    py_modules=["pd_ilc_controller"],
    data_files=[("share/ament_index/resource_index/packages", [f"resource/{PKG}"]),
                (f"share/{PKG}", ["package.xml"])],
    install_requires=["setuptools"],
    zip_safe=True,
    description="An external controller for the SCARA cell (docs/protocol.md)",
    license="Apache-2.0",
    entry_points={"console_scripts": ["pd_ilc_controller = pd_ilc_controller:main"]},
)

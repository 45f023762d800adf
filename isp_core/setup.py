"""ament_python setup of the pure-numpy ISP core (also pip-installable for offline use)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "isp_core"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        # The one set of parameter files, shared by the nodes and the offline tools.
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/config/scenarios", glob("config/scenarios/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ISP emulation maintainers",
    maintainer_email="isp-maintainers@example.com",
    description="Pure-numpy core of the two-axis ISP emulation.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "isp-sim = isp_core.cli.sim:main",
        ],
    },
)

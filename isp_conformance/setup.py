"""ament_python setup of isp_conformance (hardware-side conformance check)."""

from setuptools import find_packages, setup

PACKAGE = "isp_conformance"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ISP emulation maintainers",
    maintainer_email="isp-maintainers@example.com",
    description="ISP emulation: conformance check of a hardware-side driver node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "isp_conformance = isp_conformance.checker:main",
        ],
    },
)

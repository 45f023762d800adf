"""ament_python setup of the ROS 2 helpers shared by the ISP nodes."""

from setuptools import find_packages, setup

PACKAGE = "isp_ros_common"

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
    description="ROS 2 helpers shared by the ISP nodes.",
    license="Apache-2.0",
)

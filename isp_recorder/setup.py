"""ament_python setup of isp_recorder: record the ISP graph into rosbag2 MCAP bags, replay them."""

from setuptools import find_packages, setup

PACKAGE = "isp_recorder"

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
    description="ISP emulation: rosbag2-compatible MCAP recorder and player nodes.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "isp_record = isp_recorder.recorder_node:main",
            "isp_play = isp_recorder.player_node:main",
        ],
    },
)

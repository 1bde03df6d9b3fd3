from setuptools import find_packages, setup

package_name = "reathm_bringup"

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
    maintainer="ReaTHM-CDPR developers",
    maintainer_email="reathm-cdpr@ntnu.no",
    description="Launcher per computer role, rosbag2 recorder, and the bag analysis and report of a ReaTHM run.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "reathm-launch = reathm_bringup.launch:main",
            "reathm-record = reathm_bringup.record:main",
            "reathm-report = reathm_bringup.report:main",
            "reathm-demo = reathm_bringup.demo:main",
        ],
    },
)

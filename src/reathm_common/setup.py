from setuptools import find_packages, setup

package_name = "reathm_common"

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
    description=("Shared ROS-free helpers of ReaTHM-CDPR: validated parameters, parameter "
                 "files, the rig description, and the thin rclpy glue every node uses."),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
        ],
    },
)

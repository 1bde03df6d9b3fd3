from setuptools import find_packages, setup

package_name = "reathm_winch_driver"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # The drive EDS the CAN configurations name (package://reathm_winch_driver/eds/...): in
    # share/ for the ament index, and beside the modules for a venv.
    package_data={package_name: ["eds/*.eds"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/eds", ["reathm_winch_driver/eds/winch_drive.eds"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ReaTHM-CDPR developers",
    maintainer_email="reathm-cdpr@ntnu.no",
    description=("Winch force controllers of J-3 (feedforward, predictive, model-correcting), "
                 "their estimators, the safety supervisor and the CANopen CiA 402 drive "
                 "bridge."),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "winch_controller = reathm_winch_driver.nodes.winch_controller:main",
            "canopen_bridge = reathm_winch_driver.nodes.canopen_bridge:main",
        ],
        # The node classes by executable name, for reathm-container (several nodes in one
        # process; reathm_bringup.container).
        "reathm_nodes": [
            "winch_controller = reathm_winch_driver.nodes.winch_controller:WinchControllerNode",
            "canopen_bridge = reathm_winch_driver.nodes.canopen_bridge:CanopenBridgeNode",
        ],
    },
)

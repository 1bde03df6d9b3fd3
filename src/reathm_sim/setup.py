from setuptools import find_packages, setup

package_name = "reathm_sim"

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
    description=("Simulator of everything physical in a ReaTHM test: moored platform, cables, "
                 "J-3 winch plants, load cells, motion capture, and the ideal unpartitioned "
                 "twin."),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "basin_sim = reathm_sim.nodes.basin_sim:main",
            "one_dof_sim = reathm_sim.nodes.one_dof_sim:main",
            "force_profile = reathm_sim.nodes.force_profile:main",
            "emulated_canopen_bridge = reathm_sim.nodes.emulated_canopen_bridge:main",
            "rig_emulator = reathm_sim.nodes.rig_emulator:main",
            "reathm-cosim = reathm_sim.cosim:main",
        ],
        # The node classes by executable name, for reathm-container (several nodes in one
        # process; reathm_bringup.container).
        "reathm_nodes": [
            "basin_sim = reathm_sim.nodes.basin_sim:BasinSimNode",
            "one_dof_sim = reathm_sim.nodes.one_dof_sim:OneDofSimNode",
            "force_profile = reathm_sim.nodes.force_profile:ForceProfileNode",
            "emulated_canopen_bridge = "
            "reathm_sim.nodes.emulated_canopen_bridge:EmulatedCanopenBridgeNode",
            "rig_emulator = reathm_sim.nodes.rig_emulator:RigEmulatorNode",
        ],
    },
)

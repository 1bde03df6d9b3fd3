from setuptools import find_packages, setup

package_name = "reathm_allocation"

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
    description=("Cable kinematics W(eta) and continuously differentiable force allocation "
                 "(J-1/J-2) for overconstrained cable-driven parallel robots."),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "force_allocation = reathm_allocation.nodes.force_allocation:main",
            "reathm-placement = reathm_allocation.placement.cli:main",
        ],
        # The node classes by executable name, for reathm-container (several nodes in one
        # process; reathm_bringup.container).
        "reathm_nodes": [
            "force_allocation = reathm_allocation.nodes.force_allocation:ForceAllocationNode",
        ],
    },
)

from setuptools import find_packages, setup

package_name = "reathm_numerical"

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
    description=("Numerical substructure (mooring models, excitation) and delay compensation "
                 "by polynomial prediction for ReaTHM testing."),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "numerical_substructure = reathm_numerical.nodes.numerical_substructure:main",
            "load_reference = reathm_numerical.nodes.load_reference:main",
        ],
        # The node classes by executable name, for reathm-container (several nodes in one
        # process; reathm_bringup.container).
        "reathm_nodes": [
            "numerical_substructure = "
            "reathm_numerical.nodes.numerical_substructure:NumericalSubstructureNode",
            "load_reference = reathm_numerical.nodes.load_reference:LoadReferenceNode",
        ],
    },
)

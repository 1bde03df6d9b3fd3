import os
from glob import glob

from setuptools import find_packages, setup

package_name = "reathm_bringup"
# The repository's config/ tree (rigs, experiments, scenarios, graphs, CAN), relative to this
# file as setuptools wants data_files sources: installed to share/reathm_bringup/config, where
# a full install finds it through the ament index.
CONFIG_ROOT = os.path.join("..", "..", "config")


def _tree(source_root, target_root):
    """(target directory, [files]) for every directory of ``source_root`` holding files."""
    entries = []
    for directory, _, names in sorted(os.walk(source_root)):
        files = sorted(os.path.join(directory, name) for name in names)
        if files:
            relative = os.path.relpath(directory, source_root)
            target = target_root if relative == "." else os.path.join(target_root, relative)
            entries.append((target, files))
    return entries


setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", sorted(glob("launch/*.launch.py"))),
    ] + _tree(CONFIG_ROOT, "share/" + package_name + "/config"),
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ReaTHM-CDPR developers",
    maintainer_email="reathm-cdpr@ntnu.no",
    description=("Launcher per computer role, rosbag2 recorder, and the bag analysis and report "
                 "of a ReaTHM run."),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "reathm-launch = reathm_bringup.launch:main",
            "reathm-record = reathm_bringup.record:main",
            "reathm-report = reathm_bringup.report:main",
            "reathm-demo = reathm_bringup.demo:main",
            "reathm-container = reathm_bringup.container:main",
            "reathm-delay-sweep = reathm_bringup.delay_sweep:main",
            "reathm-demo-hosts = reathm_bringup.demo_hosts:main",
        ],
    },
)

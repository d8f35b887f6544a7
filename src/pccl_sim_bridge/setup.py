"""ament_python build of pccl_sim_bridge; also installs with pip into a virtual environment."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "pccl_sim_bridge"

setup(
    name=PACKAGE,
    version="0.1.0",
    # The package sits at the project root (ament_python's layout); saying so lets an
    # editable pip install use a plain .pth entry instead of an import hook, which
    # setuptools installs with a BuildBackendWarning.
    package_dir={"": "."},
    packages=find_packages(exclude=["test", "tests"]),
    package_data={PACKAGE: ["description/*.urdf"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="PCCL reach stack maintainers",
    maintainer_email="maintainers@pccl-reach.dev",
    description=(
        "The arm side of PCCL: UR5e description, Pinocchio FK, goal sampler, "
        "MuJoCo simulator and the arm nodes."
    ),
    license="BSD-3-Clause",
    entry_points={"console_scripts": [
        "sim_node = pccl_sim_bridge.sim_node:main",
        "ur_bridge_node = pccl_sim_bridge.ur_bridge_node:main",
        "viewer = pccl_sim_bridge.viewer.app:main",
    ]},
)

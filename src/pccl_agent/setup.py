"""ament_python build of pccl_agent; also installs with pip into a virtual environment."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "pccl_agent"

setup(
    name=PACKAGE,
    version="0.1.0",
    # The package sits at the project root (ament_python's layout); saying so lets an
    # editable pip install use a plain .pth entry instead of an import hook, which
    # setuptools installs with a BuildBackendWarning.
    package_dir={"": "."},
    packages=find_packages(exclude=["test", "tests"]),
    package_data={PACKAGE: ["policies/*/*"], f"{PACKAGE}.research": ["templates/*.md"]},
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
        "The learning side of PCCL: reach task, DDPG with UVFA, trainer, "
        "train/evaluate/serve entry points."
    ),
    license="BSD-3-Clause",
    entry_points={"console_scripts": [
        "train = pccl_agent.apps.train:main",
        "evaluate = pccl_agent.apps.evaluate:main",
        "serve = pccl_agent.apps.serve:main",
    ]},
)

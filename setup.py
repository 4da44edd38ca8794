"""What pyproject.toml cannot say: the top-level ``airframes/`` and ``mission_configs/`` folders ship
inside the package, as ``sim.airframes`` and ``companion.mission_configs``.

``[tool.setuptools.packages.find]`` only finds packages where they lie, so the package list is made
here: everything under ``companion/`` and ``sim/``, plus each data folder (a package of its own so that
an editable install maps it too) and its subfolders (JSBSim model directories). Their files are package
data (``[tool.setuptools.package-data]``); ``companion/resources.py`` finds them by package name.
"""

from setuptools import find_namespace_packages, setup

DATA_PACKAGES = {"sim.airframes": "airframes", "companion.mission_configs": "mission_configs"}


def data_packages(package: str, folder: str) -> list[str]:
    """``package`` and one package per subfolder of ``folder``."""
    return [package, *(f"{package}.{sub}" for sub in find_namespace_packages(where=folder))]


setup(
    packages=[
        *find_namespace_packages(include=["companion*", "sim*"]),
        *(name for package, folder in DATA_PACKAGES.items() for name in data_packages(package, folder)),
    ],
    package_dir=DATA_PACKAGES,
)

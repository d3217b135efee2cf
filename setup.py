"""Package discovery (everything else is in pyproject.toml).

Every folder under ``lerobot_clip_rt/`` is a package of the distribution, found, not listed, so
a new subpackage cannot be left out. The project keeps two folders at the top level that install
as subpackages: ``converters/`` (``lerobot_clip_rt.converters``) and ``configs/``
(``lerobot_clip_rt.configs``).
"""

from setuptools import find_namespace_packages, setup

TOP_LEVEL_SUBPACKAGES = {"lerobot_clip_rt.converters": "converters", "lerobot_clip_rt.configs": "configs"}
NOT_PACKAGES = ["*__pycache__*"]

packages = find_namespace_packages(include=["lerobot_clip_rt", "lerobot_clip_rt.*"], exclude=NOT_PACKAGES)
for package, folder in TOP_LEVEL_SUBPACKAGES.items():
    packages += [package, *(f"{package}.{sub}" for sub in find_namespace_packages(folder, exclude=NOT_PACKAGES))]

setup(packages=packages, package_dir=TOP_LEVEL_SUBPACKAGES)

"""Packages for setuptools; everything else is in pyproject.toml.

The configs stay in the top-level conf/ (their one source); the wheel ships them as the package
footsteps.conf (conf/<group>/ as footsteps.conf.<group>), where footsteps.conf_dir finds them in
an installed copy.
"""

from pathlib import Path

from setuptools import find_packages, setup

CONF_PACKAGES = {
    ".".join(("footsteps.conf", *folder.relative_to("conf").parts)): ["*.yaml"]
    for folder in [Path("conf"), *sorted(p for p in Path("conf").rglob("*") if p.is_dir())]
}

setup(
    packages=find_packages(include=["footsteps", "footsteps.*"]) + list(CONF_PACKAGES),
    package_dir={"footsteps.conf": "conf"},
    package_data=CONF_PACKAGES,
)

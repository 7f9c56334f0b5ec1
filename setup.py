"""The package layout: the folders at the top of the repository install as ``cograsp.<folder>``.

Everything else (metadata, dependencies, entry points) is in pyproject.toml.
"""

from setuptools import find_packages, setup

PARTS = ("runtime", "drivers", "export", "sim_twin", "learning")

packages = ["cograsp"]
package_dir = {"cograsp": "cograsp"}
for part in PARTS:
    package_dir[f"cograsp.{part}"] = part
    packages += [f"cograsp.{part}"] + [f"cograsp.{part}.{sub}" for sub in find_packages(part)]

setup(packages=packages, package_dir=package_dir)

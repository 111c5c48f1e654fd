"""colcon (ament_python) build of pierlio for ROS 2 Jazzy: `colcon build` in a workspace holding this repo.

colcon on Jazzy does not build a pyproject-only package, so this folder carries what ament_python needs;
`pierlio` here is a symlink to the repository's package, so both installs ship the same code. pip users
keep using the repository's pyproject.toml (`pip install -e .`), which ignores this folder.
"""

from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "pierlio"
HERE = Path(__file__).resolve().parent


def _files(folder: str) -> list[str]:
    return sorted(str(p.relative_to(HERE)) for p in (HERE / folder).iterdir() if p.is_file())


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={PACKAGE: ["config/*.yaml", "py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", _files("launch")),
        (f"share/{PACKAGE}/config", _files("config")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="pierlio maintainers",
    maintainer_email="pierlio@example.invalid",
    description="LiDAR-inertial localization and navigation for small USVs under port piers",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{PACKAGE} = {PACKAGE}.app.cli:main"]},
)

"""Packages of the wheel: ``hiss_gen*`` and ``d3roma*``, plus the bundled data folders of the
repository (``scenes/``, ``materials/``, ``projector_patterns/``, which stay at the top level
where the docs refer to them) as ``hiss_gen/data/{scenes,materials,projector_patterns}``, the
place ``hiss_gen/__init__.py`` looks for them in an installed package. Everything else is in
pyproject.toml."""

from setuptools import find_packages, setup

DATA = ("scenes", "materials", "projector_patterns")
DATA_FILES = ["*.yaml", "*.yml", "*.png", "*.md", "*.py"]

setup(
    packages=find_packages(include=["hiss_gen*", "d3roma*"]) + [f"hiss_gen.data.{d}" for d in DATA],
    package_dir={f"hiss_gen.data.{d}": d for d in DATA},
    package_data={
        "": ["*.yaml", "*.png", "*.json"],
        **{f"hiss_gen.data.{d}": DATA_FILES for d in DATA},
    },
)

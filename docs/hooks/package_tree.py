"""MkDocs hook: the source tree of the installed ``gearlib`` package for mkdocstrings.

``components/`` and ``systems/`` sit at the top of the repository and are installed as
``gearlib.components`` and ``gearlib.systems`` (``package-dir`` in ``pyproject.toml``). Griffe,
which mkdocstrings uses to read the sources, finds a package by its folders, so it would not
find ``gearlib.components`` under ``gearlib/``. Before each build this hook lays the package out
as it is installed, in ``build/api-src/gearlib`` (``paths`` in ``mkdocs.yml``), from the
``package-dir`` mapping of ``pyproject.toml``.
"""
from __future__ import annotations

import pathlib
import shutil

from mkdocs.plugins import event_priority

try:
    import tomllib
except ImportError:  # Python 3.10: the docs extra installs tomli
    import tomli as tomllib

ROOT = pathlib.Path(__file__).resolve().parents[2]
TREE = ROOT / "build" / "api-src"


def package_tree(root=ROOT, tree=TREE):
    """Copy each package of ``[tool.setuptools.package-dir]`` to its installed place under
    ``tree`` (only ``.py`` files); returns ``tree``."""
    config = tomllib.loads((root / "pyproject.toml").read_text())
    mapping = config["tool"]["setuptools"]["package-dir"]
    if tree.exists():
        shutil.rmtree(tree)
    for package, folder in mapping.items():
        dest = tree.joinpath(*package.split("."))
        dest.mkdir(parents=True, exist_ok=True)
        for src in (root / folder).glob("*.py"):
            shutil.copy2(src, dest / src.name)
    # subpackages that live inside their parent's folder (gearlib.sensitivity)
    for package in config["tool"]["setuptools"]["packages"]:
        if package in mapping:
            continue
        parent, _, leaf = package.rpartition(".")
        folder = root / mapping[parent] / leaf
        dest = tree.joinpath(*package.split("."))
        dest.mkdir(parents=True, exist_ok=True)
        for src in folder.glob("*.py"):
            shutil.copy2(src, dest / src.name)
    return tree


@event_priority(100)  # before mkdocstrings reads its paths
def on_config(config):
    package_tree()
    return config

"""Where our models live, and the Drake package that names them (``package://tai_drake/models/...``).

Models ship in the repository's ``models/`` folder beside ``package.xml`` (no ``drake_models``: it would be
downloaded at run time, which this project never does). ``TAI_DRAKE_ROOT`` overrides the location.
"""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path

PACKAGE_NAME = "tai_drake"


@cache
def models_root() -> Path:
    """The directory holding ``package.xml`` and ``models/``."""
    env = os.environ.get("TAI_DRAKE_ROOT")
    if env:
        return Path(env).resolve()
    here = Path(__file__).resolve().parent
    for candidate in (here, *here.parents):
        if (candidate / "package.xml").is_file() and (candidate / "models").is_dir():
            return candidate
    raise FileNotFoundError(
        "cannot find the tai_drake models (package.xml + models/); install with 'pip install -e .' "
        "from the repository or set TAI_DRAKE_ROOT"
    )


def cache_dir() -> Path:
    """Where learned models and other derived tables are cached: ``$TAI_DRAKE_CACHE``, else
    ``~/.cache/tai_drake``."""
    return Path(os.environ.get("TAI_DRAKE_CACHE", Path.home() / ".cache" / "tai_drake"))


def add_tai_drake_package(package_map) -> None:
    """Register ``package://tai_drake`` in a Drake ``PackageMap`` (idempotent)."""
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(models_root() / "package.xml"))


def offline_parser(plant):
    """A Drake ``Parser`` that knows ``package://tai_drake`` and no package that would need a download.

    Drake's default package map registers the remote-only ``drake_models``; with
    ``DRAKE_ALLOW_NETWORK`` restricted (as in our tests) that registration alone makes ``Parser()`` throw.
    Networking for the package map is allowed for the constructor only, then ``drake_models`` is removed,
    so parsing stays strictly offline.
    """
    from pydrake.multibody.parsing import Parser

    old = os.environ.get("DRAKE_ALLOW_NETWORK")
    if old is not None and "package_map" not in old.split(":"):
        os.environ["DRAKE_ALLOW_NETWORK"] = ":".join(v for v in (old, "package_map") if v and v != "none")
    try:
        parser = Parser(plant)
    finally:
        if old is not None:
            os.environ["DRAKE_ALLOW_NETWORK"] = old
    package_map = parser.package_map()
    if package_map.Contains("drake_models"):
        package_map.Remove("drake_models")
    add_tai_drake_package(package_map)
    return parser

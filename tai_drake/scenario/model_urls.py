"""Where a scenario's model URL points: ``package://tai_drake/...`` or a path relative to the scenario file."""

from pathlib import Path

from pydrake.multibody.parsing import PackageMap

from tai_drake.model_paths import add_tai_drake_package


def _package_map() -> PackageMap:
    pm = PackageMap.MakeEmpty()
    add_tai_drake_package(pm)
    return pm


def resolve_model_url(url: str, base_dir: Path, package_map: PackageMap | None = None) -> Path:
    """Absolute file path of a ``package://`` URL or a path relative to the scenario file."""
    if url.startswith("package://"):
        pm = package_map or _package_map()
        package, _, rest = url[len("package://"):].partition("/")
        if not pm.Contains(package):
            raise FileNotFoundError(f"unknown package {package!r}")
        return Path(pm.GetPath(package)) / rest
    if url.startswith("file://"):
        return Path(url[len("file://"):])
    p = Path(url)
    return p if p.is_absolute() else base_dir / p

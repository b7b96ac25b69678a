"""Where the workcell's models live, and ``package://pps_drake/...`` URLs resolved to files."""

from __future__ import annotations

from pathlib import Path

from pydrake.multibody.parsing import PackageMap

MODELS_DIR = Path(__file__).resolve().parent / "data"
PACKAGE = "pps_drake"


def models_dir() -> Path:
    """The package's model folder, ``pps_drake/data`` (package data: shipped in a wheel and
    by ``pip install .``)."""
    if not (MODELS_DIR / "package.xml").is_file():
        raise FileNotFoundError(
            f"pps_drake models not found at {MODELS_DIR}: the installation is incomplete; "
            "reinstall the project (`pip install .` or `pip install -e .`)"
        )
    return MODELS_DIR


def add_package(package_map: PackageMap) -> None:
    """Registers ``package://pps_drake`` in a Drake package map (once)."""
    if not package_map.Contains(PACKAGE):
        package_map.Add(PACKAGE, str(models_dir()))


def resolve_model_url(url: str) -> Path:
    """The file a model URL names: ``package://pps_drake/...``, ``file:///absolute/path`` (a
    user's own model) or a plain path."""
    prefix = f"package://{PACKAGE}/"
    if url.startswith(prefix):
        return models_dir() / url[len(prefix) :]
    if url.startswith("file://"):
        return Path(url[len("file://") :])
    if url.startswith("package://"):
        raise ValueError(f"{url!r} is not in package {PACKAGE!r} (no other packages are available)")
    return Path(url)

"""Where the workcell's models live, and ``package://pps_drake/...`` URLs resolved to files."""

from __future__ import annotations

import functools
from pathlib import Path
from urllib.parse import unquote, urlparse

from pydrake.multibody.parsing import PackageMap, Parser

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
        return Path(unquote(urlparse(url).path))
    if url.startswith("package://"):
        raise ValueError(f"{url!r} is not in package {PACKAGE!r} (no other packages are available)")
    return Path(url)


def as_url(path_or_url: str, base: Path) -> str:
    """A model named the ways a user writes it, as a URL Drake loads: ``package://`` and
    ``file://`` URLs as they are; a plain path, ``~`` expanded and a relative one taken from
    ``base`` (the scenario file's folder), as ``file:///absolute/path``."""
    if path_or_url.startswith(("package://", "file://")):
        return path_or_url
    path = Path(path_or_url).expanduser()
    if not path.is_absolute():
        path = base / path
    return path.resolve().as_uri()


@functools.cache
def model_bodies(url: str) -> tuple[str, ...]:
    """The names of the bodies (links) of the model at ``url``, parsed by Drake alone in a
    plant of its own. Raises ValueError with Drake's reason when Drake cannot load it."""
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    add_package(parser.package_map())
    try:
        instances = parser.AddModels(url=url)
    except (RuntimeError, ValueError) as e:
        reason = " ".join(str(e).split())
        raise ValueError(f"Drake cannot load it: {reason[:300]}") from None
    return tuple(plant.get_body(b).name() for m in instances for b in plant.GetBodyIndices(m))

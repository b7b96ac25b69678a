"""Where the workcell's models live, and ``package://pps_drake/...`` URLs resolved to files."""

from __future__ import annotations

import functools
from pathlib import Path

from pydrake.multibody.parsing import PackageMap, Parser

MODELS_DIR = Path(__file__).resolve().parents[1] / "data"  # pps_drake/data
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
        # Drake takes what follows ``file://`` as the path itself (it decodes no %-escapes).
        return Path(url[len("file://") :])
    if url.startswith("package://"):
        raise ValueError(f"{url!r} is not in package {PACKAGE!r} (no other packages are available)")
    return Path(url)


def as_url(path_or_url: str, base: Path) -> str:
    """A model named the ways a user writes it, as a URL Drake loads: ``package://`` and
    ``file://`` URLs as they are; a plain path, ``~`` expanded and a relative one taken from
    ``base`` (the scenario file's folder), as ``file:///absolute/path``: the path as it is,
    spaces and non-ASCII letters too, since Drake decodes no %-escapes (``Path.as_uri``'s
    ``my%20dir`` would name a folder that does not exist)."""
    if path_or_url.startswith(("package://", "file://")):
        return path_or_url
    path = Path(path_or_url).expanduser()
    if not path.is_absolute():
        path = base / path
    return f"file://{path.resolve()}"


@functools.cache
def model_bodies(url: str) -> tuple[str, ...]:
    """The names of the bodies (links) of the model at ``url``, parsed by Drake alone in a
    plant of its own, with a scene graph, so that its meshes are found as well. Raises
    ValueError with Drake's reason when Drake cannot load it."""
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    parser = Parser(plant)
    add_package(parser.package_map())
    try:
        instances = parser.AddModels(url=url)
    except (RuntimeError, ValueError) as e:
        reason = " ".join(str(e).split())
        raise ValueError(f"Drake cannot load it: {reason[:300]}") from None
    return tuple(plant.get_body(b).name() for m in instances for b in plant.GetBodyIndices(m))


# Each shape's sizes (SDFormat: child elements; URDF: attributes), and how many numbers each
# holds. SDFormat replaces a size <= 0 with its default (a box of 1 m) and Drake a mass <= 0
# with 1 kg, each with a warning only: named here instead, before a wrong object is simulated.
_SHAPE_SIZES = {
    "box": {"size": 3},
    "sphere": {"radius": 1},
    "cylinder": {"radius": 1, "length": 1},
    "capsule": {"radius": 1, "length": 1},
    "ellipsoid": {"radii": 3},
}


# An <inertia>'s moments and products (SDFormat: child elements; URDF: attributes), with
# SDFormat's defaults for those not given. Drake warns of one no body can have (a negative
# moment, one above the sum of the other two) and simulates the link with another.
_INERTIA = {"ixx": 1.0, "iyy": 1.0, "izz": 1.0, "ixy": 0.0, "ixz": 0.0, "iyz": 0.0}


def object_model_problem(path: Path) -> str | None:
    """What makes the model file at ``path`` no physical object, or None: a mass that is not
    a positive number, an inertia no body can have, or a shape with a size that is not
    (``<box><size>0 ...``). A file that is not XML is left for Drake to name."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return None

    def numbers(text: str | None) -> list[float] | None:
        try:
            return [float(v) for v in (text or "").split()]
        except ValueError:
            return None

    for element in root.iter():
        tag = element.tag.rsplit("}", 1)[-1]
        if tag == "mass":
            text = element.get("value", element.text)
            values = numbers(text)
            if not values or len(values) != 1 or not values[0] > 0 or values[0] == float("inf"):
                return f"<mass> is {(text or '').strip()!r}; expected a positive mass (kg)"
        if tag == "inertia" and (problem := _inertia_problem(element, numbers)):
            return problem
        for name, count in _SHAPE_SIZES.get(tag, {}).items():
            child = element.find(name) if element.get(name) is None else None
            text = element.get(name) if child is None else child.text
            if text is None:
                continue  # SDFormat's own default
            values = numbers(text)
            if (
                values is None
                or len(values) != count
                or not all(0 < v < float("inf") for v in values)
            ):
                return (
                    f"<{tag}> {name} is {text.strip()!r}; expected {count} positive "
                    f"size{'s' if count > 1 else ''} (m)"
                )
    return None


def _inertia_problem(element, numbers) -> str | None:
    """Why an <inertia> element is no body's (as Drake judges it), or None."""
    from pydrake.multibody.tree import RotationalInertia

    given = {}
    for name, default in _INERTIA.items():
        child = element.find(name) if element.get(name) is None else None
        text = element.get(name) if child is None else child.text
        values = [default] if text is None else numbers(text)
        given[name] = values[0] if values and len(values) == 1 else float("nan")
    if RotationalInertia(*given.values()).CouldBePhysicallyValid():
        return None
    shown = ", ".join(f"{name} {value:g}" for name, value in given.items())
    return (
        f"<inertia> is {shown}; expected a body's: moments not negative, each at most the "
        "sum of the other two"
    )

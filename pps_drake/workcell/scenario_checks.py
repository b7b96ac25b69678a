"""Checks of a scenario's YAML and parts that need no ``Scenario``: every key known and of its
type (``check_node``, against the schema's fields), no key given twice (``unique_keys``), a
camera Drake can render (``check_camera``), a model Drake loads (``check_model``); each
failure a ``ScenarioError`` naming the source and the key."""

# No "from __future__ import annotations": schema_fields reads real field types.

import dataclasses
import functools
import math
import re
import typing
from pathlib import Path
from xml.etree import ElementTree

import yaml
from pydrake.systems.sensors import CameraConfig

from pps_drake.workcell.models import model_bodies, object_model_problem, resolve_model_url

MAX_IMAGE_SIDE = 4096  # pixels: a camera larger than this renders for minutes and fills memory


class ScenarioError(ValueError):
    """A scenario that cannot be loaded or used; the message names file, key and value."""


class TagTolerantLoader(yaml.SafeLoader):
    """Reads Drake's tagged YAML (``!Rpy``, ``!FovDegrees``) as plain data for key checks,
    with YAML 1.2's numbers, as Drake reads them: ``4e-3`` and ``1e308`` are floats (YAML 1.1,
    PyYAML's, wants a dot in them)."""


def unique_keys(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    """A mapping whose keys are all different: YAML keeps the last of two equal keys, which
    hides a mistake; this names it."""
    seen: set = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            mark = key_node.start_mark
            raise yaml.constructor.ConstructorError(
                None, None, f"key {key!r} is given twice (line {mark.line + 1})"
            )
        seen.add(key)
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


TagTolerantLoader.construct_mapping = unique_keys  # type: ignore[method-assign]
TagTolerantLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def tagged(loader: yaml.SafeLoader, suffix: str, node: yaml.Node):
    """A tagged node as plain data; a ``!Rpy`` whose ``deg`` is not three numbers is named
    by its line here, where Drake's reader would say only that no overload takes it."""
    if not isinstance(node, yaml.MappingNode):
        return loader.construct_object(node)
    value = loader.construct_mapping(node, deep=True)
    deg = value.get("deg") if suffix == "Rpy" else None
    if deg is not None and not (
        isinstance(deg, list)
        and len(deg) == 3
        and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in deg)
    ):
        raise yaml.constructor.ConstructorError(
            None,
            None,
            f"!Rpy deg is {deg!r}; expected 3 numbers (roll, pitch, yaw)",
            node.start_mark,
        )
    return value


TagTolerantLoader.add_multi_constructor("!", tagged)


def schema_fields(schema) -> dict[str, object] | None:
    if dataclasses.is_dataclass(schema):
        return {f.name: f.type for f in dataclasses.fields(schema)}
    if hasattr(schema, "__fields__"):
        return {f.name: f.type for f in schema.__fields__}
    return None


def shown(value, most: int = 200) -> str:
    """A value as a message shows it: its repr, cut to ``most`` characters (a YAML alias
    expanded a thousandfold is a value too)."""
    text = repr(value)
    return text if len(text) <= most else f"{text[:most]}... ({len(text)} characters)"


def check_node(node, schema, key: str, source: str) -> None:
    """Checks keys and primitive types of parsed YAML against the schema, naming the key."""

    def fail(expected: str):
        raise ScenarioError(f"{source}: key {key!r} has value {shown(node)}; expected {expected}")

    fields = schema_fields(schema)
    origin = typing.get_origin(schema)
    if fields is not None:
        if not isinstance(node, dict):
            fail(f"a mapping with keys {sorted(fields)}")
        for name, value in node.items():
            child = f"{key}.{name}" if key else str(name)
            if name not in fields:
                raise ScenarioError(
                    f"{source}: unknown key {child!r}; expected one of {sorted(fields)}"
                )
            check_node(value, fields[name], child, source)
    elif origin in (dict, typing.Mapping) or schema is dict:
        if not isinstance(node, dict):
            fail("a mapping")
        value_schema = typing.get_args(schema)[1]
        for name, value in node.items():
            check_node(value, value_schema, f"{key}.{name}", source)
    elif origin is list:
        if not isinstance(node, list):
            fail("a list")
        for i, value in enumerate(node):
            check_node(value, typing.get_args(schema)[0], f"{key}[{i}]", source)
    elif schema is float and (isinstance(node, bool) or not isinstance(node, (int, float))):
        fail("a number")
    elif schema is float and not math.isfinite(node):
        fail("a finite number")
    elif schema is int and (isinstance(node, bool) or not isinstance(node, int)):
        fail("an integer")
    elif schema is bool and not isinstance(node, bool):
        fail("true or false")
    elif schema is str and not isinstance(node, str):
        fail("a string")


def check_camera(camera: CameraConfig, key: str, fail) -> None:
    """The image size, focal length, clipping and depth ranges Drake's renderer needs, named
    by key before Drake refuses them without one."""
    for field_name in ("width", "height"):
        size = getattr(camera, field_name)
        if not 2 <= size <= MAX_IMAGE_SIDE:  # Drake puts the optical centre inside the image
            fail(f"{key}.{field_name}", size, f"2 to {MAX_IMAGE_SIDE} pixels")
    try:
        X_PB = camera.X_PB.GetDeterministicValue().GetAsMatrix4()
    except RuntimeError:  # a NaN in a !Rpy, or a distribution
        X_PB = None
    if X_PB is None or not all(math.isfinite(x) for x in X_PB.flat):
        pose = f"translation {camera.X_PB.translation}, rotation {camera.X_PB.rotation.value}"
        fail(f"{key}.X_PB", pose, "a fixed pose in finite numbers")
    focal = camera.focal
    if isinstance(focal, CameraConfig.FovDegrees):
        for axis in ("x", "y"):
            value = getattr(focal, axis)
            if value is not None and not 0 < value < 180:
                fail(f"{key}.focal.{axis}", value, "a field of view between 0 and 180 degrees")
        if focal.x is None and focal.y is None:
            fail(f"{key}.focal", "FovDegrees with neither x nor y", "x or y (degrees)")
    else:
        for axis in ("x", "y"):
            value = getattr(focal, axis)
            if value is not None and not value > 0:
                fail(f"{key}.focal.{axis}", value, "a positive focal length (pixels)")
    if not 0 < camera.clipping_near < camera.clipping_far:
        fail(
            f"{key}.clipping_near",
            [camera.clipping_near, camera.clipping_far],
            "0 < clipping_near < clipping_far (m)",
        )
    if not 0 < camera.z_near < camera.z_far:  # Drake checks the range, depth or not
        fail(f"{key}.z_near", [camera.z_near, camera.z_far], "0 < z_near < z_far (m)")
    if not camera.fps > 0:
        fail(f"{key}.fps", camera.fps, "a positive frame rate")


def check_model(url: str, key: str, source: str, one_body: bool = False) -> None:
    """The model exists and Drake loads it; an object's (``one_body``) is one rigid body."""
    try:
        path = resolve_model_url(url)
    except ValueError as e:
        raise ScenarioError(f"{source}: key {key!r}: {e}") from None
    if not path.is_file():
        raise ScenarioError(f"{source}: key {key!r} names model {url!r}, but {path} does not exist")
    if not one_body:
        return
    problem = object_model_problem(path)
    if problem:
        raise ScenarioError(f"{source}: key {key!r}: model {path}: {problem}; fix the model file")
    try:
        bodies = model_bodies(url)
    except ValueError as e:
        raise ScenarioError(f"{source}: key {key!r}: model {path}: {e}") from None
    if len(bodies) != 1:
        raise ScenarioError(
            f"{source}: key {key!r}: model {path} has {len(bodies)} links {list(bodies)}; "
            "an object is one rigid body, one link"
        )


def changed_keys(before, now, key: str, most: int = 5) -> list[tuple[str, object, object]]:
    """(dotted key, value before, value now) for each key whose value differs between
    ``before`` and ``now`` (dicts, or a scenario's YAML text, read as YAML), ``most`` at
    most."""
    if isinstance(before, str) and isinstance(now, str) and "\n" in before + now:
        before, now = (yaml.load(t, Loader=TagTolerantLoader) for t in (before, now))
    if isinstance(before, dict) and isinstance(now, dict):
        found = []
        for k in sorted(set(before) | set(now), key=str):
            found += changed_keys(before.get(k), now.get(k), f"{key}.{k}" if key else k, most)
        return found[:most]
    return [] if before == now else [(key, before, now)]


CONTACT_MODELS = ("point", "hydroelastic", "hydroelastic_with_fallback")  # Drake's names
CONTACT_APPROXIMATIONS = ("", "tamsi", "sap", "similar", "lagged")


def check_noise_and_contact(noise, plant, fail) -> None:
    """The image noise's spreads, share and seed, and the plant's contact model, named by
    key before numpy or Drake refuses them without one (``fail(key, value, expected)``)."""
    for key in ("rgb_sigma", "brightness_jitter", "depth_sigma"):
        if not getattr(noise, key) >= 0:
            fail(f"image_noise.{key}", getattr(noise, key), "a standard deviation, 0 or more")
    if not 0 <= noise.depth_dropout <= 1:
        fail("image_noise.depth_dropout", noise.depth_dropout, "a fraction of pixels, 0 to 1")
    if not 0 <= noise.seed < 2**32:
        fail("image_noise.seed", noise.seed, "a seed from 0 to 2**32 - 1")
    for key, known in (
        ("contact_model", CONTACT_MODELS),
        ("discrete_contact_approximation", CONTACT_APPROXIMATIONS),
    ):
        if getattr(plant, key) not in known:
            fail(
                f"plant_config.{key}", getattr(plant, key), f"one of {', '.join(map(repr, known))}"
            )


def yaml_problem(error: yaml.YAMLError) -> str:
    """A YAML parse error in one line: what is wrong and where (line and column, from 1)."""
    mark = getattr(error, "problem_mark", None)
    problem = getattr(error, "problem", None) or str(error).splitlines()[0]
    context = getattr(error, "context", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
    return f"{context + ': ' if context else ''}{problem}{where}"


def schema_problem(error: Exception) -> str:
    """Drake's YAML reader's error in one line. A value of the wrong shape for a Drake
    type (a rotation's ``deg`` of two numbers) reaches here as pybind11's list of the
    constructor's overloads, which names neither the key nor the shape: said plainly."""
    text = str(error)
    if "incompatible function arguments" in text:
        invoked = text.rsplit("Invoked with types:", 1)[-1].strip()
        return (
            "a value has the wrong shape for its Drake type (" + invoked + "), e.g. a "
            "rotation's 'deg' needs 3 numbers and a translation 3; check the transforms' "
            "values (X_PB, X_WB)"
        )
    return " ".join(text.split())


ARM_JOINTS = tuple(f"left_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2"))


@functools.cache
def joint_limits(urdf: Path) -> dict[str, tuple[float, float]]:
    """The revolute joints' limits (rad) a URDF file gives, by joint name; none for a file
    that is not URDF (Drake names what it cannot load)."""
    try:
        root = ElementTree.parse(urdf).getroot()
    except (OSError, ElementTree.ParseError):
        return {}
    limits = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if limit is not None and "lower" in limit.attrib and "upper" in limit.attrib:
            limits[joint.get("name")] = (float(limit.get("lower")), float(limit.get("upper")))
    return limits


def check_arm_position(q: list[float], urdf: Path, fail) -> None:
    """Each joint of the arm's start within the robot model's limits (a start past them is
    one no node of a graph can hold, and Drake's controllers pull the arm through the table
    to reach it)."""
    limits = joint_limits(urdf)
    for name, value in zip(ARM_JOINTS, q, strict=False):
        if name in limits:
            low, high = limits[name]
            if not low - 1e-9 <= value <= high + 1e-9:
                fail(
                    f"initial_arm_position ({name})",
                    value,
                    f"{low:g} to {high:g} rad ({urdf.name})",
                )

"""Writes pps_drake/data/baxter/baxter.urdf from the public Baxter URDF and SRDF.

The source (Rethink Robotics, BSD; the copy shipped in example-robot-data) gives the
kinematics, joint limits, masses and the gripper's finger travel. Drake cannot read its
Collada meshes, so this script keeps every fact of the source and changes only what Drake
needs changed:

- mesh geometry is replaced by primitives: each link's own collision primitives become its
  visual too, and the torso, pedestal and head (mesh-only in the source) get boxes and
  cylinders of about their size;
- the gripper (base, fingers and finger tips) is drawn in one marker colour, the "simple
  image processing" hook of the reach paper (§I.C: G(I) is found by segmentation);
- the head pan, the right arm (at Baxter's "tucked" pose) and the right gripper are welded,
  folding each joint's angle into its origin, so that the plant has only the agent's DOFs;
- the left arm's 7 revolute joints and both left fingers get actuators (the source has no
  arm transmissions); the right finger's ``<mimic>`` is dropped because both fingers are
  driven from one opening command;
- the SRDF's ``disable_collisions`` pairs become Drake collision filter groups, so that the
  filters hold wherever the model is parsed (simulation and collision checker alike);
- the finger pads get compliant hydroelastic properties for stable grasps under SAP.

Run from the repository root: ``python tools/make_baxter_model.py [REFERENCE_DIR]``.
``tests/test_models.py`` checks that the committed file is what this script writes.
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_REFERENCE = REPO.parent / "shared" / "reference" / "baxter_description"
OUT = REPO / "pps_drake" / "data" / "baxter" / "baxter.urdf"

DRAKE_NS = "http://drake.mit.edu"
ARM_JOINTS = [f"left_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")]
FINGER_JOINTS = ["l_gripper_l_finger_joint", "l_gripper_r_finger_joint"]
GRIPPER_LINKS = {
    "left_gripper_base_link",
    "l_gripper_l_finger",
    "l_gripper_r_finger",
    "l_gripper_l_finger_tip",
    "l_gripper_r_finger_tip",
}
FINGER_PAD_LINKS = GRIPPER_LINKS - {"left_gripper_base_link"}
MARKER_RGBA = "1 0 1 1"  # magenta: a colour no object or background part has.
# Baxter's tucked pose for the right arm (s0, s1, e0, e1, w0, w1, w2), radians.
RIGHT_ARM_TUCK = {
    "right_s0": 0.08,
    "right_s1": -1.0,
    "right_e0": -1.19,
    "right_e1": 1.94,
    "right_w0": 0.67,
    "right_w1": 1.03,
    "right_w2": -0.5,
}
WELDED_AT = {**RIGHT_ARM_TUCK, "head_pan": 0.0}
WELDED_AT_ZERO_PREFIX = ("r_gripper_",)

# Authored primitives for links whose source geometry is mesh only: (xyz, rpy, shape).
AUTHORED_GEOMETRY = {
    "torso": [
        ("-0.07 0 0.12", "0 0 0", '<box size="0.26 0.30 0.50"/>'),
    ],
    "pedestal": [
        ("-0.05 0 -0.55", "0 0 0", '<cylinder length="0.62" radius="0.09"/>'),
        ("-0.05 0 -0.89", "0 0 0", '<box size="0.60 0.60 0.08"/>'),
    ],
    "head": [
        ("0.02 0 0.03", "0 0 0", '<box size="0.10 0.16 0.12"/>'),
    ],
    "screen": [
        ("0.0 0 0", "0 0 0", '<box size="0.02 0.30 0.20"/>'),
    ],
}


def _rpy_to_matrix(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _matrix_to_rpy(R: np.ndarray) -> np.ndarray:
    pitch = np.arcsin(-np.clip(R[2, 0], -1.0, 1.0))
    roll = np.arctan2(R[2, 1], R[2, 2])
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _fmt(values) -> str:
    return " ".join(f"{v:.10g}" for v in values)


def _weld(joint: ET.Element, angle: float) -> None:
    """Turns a revolute or prismatic joint into a fixed one at ``angle``."""
    origin = joint.find("origin")
    axis = np.array([float(v) for v in joint.find("axis").get("xyz").split()])
    R = _rpy_to_matrix(np.array([float(v) for v in origin.get("rpy").split()]))
    xyz = np.array([float(v) for v in origin.get("xyz").split()])
    if joint.get("type") == "revolute":
        R = R @ _axis_angle(axis, angle)
    else:
        xyz = xyz + R @ axis * angle
    origin.set("rpy", _fmt(_matrix_to_rpy(R)))
    origin.set("xyz", _fmt(xyz))
    joint.set("type", "fixed")
    for tag in ("axis", "limit", "dynamics", "mimic"):
        for child in joint.findall(tag):
            joint.remove(child)


def _has_mesh(element: ET.Element) -> bool:
    return element.find("geometry/mesh") is not None


def _visual(xyz: str, rpy: str, shape: str, rgba: str, name: str) -> ET.Element:
    return ET.fromstring(
        f'<visual><origin xyz="{xyz}" rpy="{rpy}"/><geometry>{shape}</geometry>'
        f'<material name="{name}"><color rgba="{rgba}"/></material></visual>'
    )


def _collision(xyz: str, rpy: str, shape: str) -> ET.Element:
    return ET.fromstring(
        f'<collision><origin xyz="{xyz}" rpy="{rpy}"/><geometry>{shape}</geometry></collision>'
    )


def _rework_link(link: ET.Element) -> None:
    name = link.get("name")
    colour = ("grey", "0.35 0.35 0.35 1")
    for visual in link.findall("visual"):
        material = visual.find("material")
        if material is not None and material.find("color") is not None:
            colour = (material.get("name"), material.find("color").get("rgba"))
        tiny = visual.find("geometry/sphere")
        if _has_mesh(visual) or (tiny is not None and float(tiny.get("radius")) < 0.01):
            link.remove(visual)
    for collision in link.findall("collision"):
        if _has_mesh(collision):
            link.remove(collision)
        material = collision.find("material")
        if material is not None:
            collision.remove(material)
    insert_at = 0
    for xyz, rpy, shape in AUTHORED_GEOMETRY.get(name, []):
        link.insert(insert_at, _collision(xyz, rpy, shape))
        link.insert(insert_at, _visual(xyz, rpy, shape, colour[1], colour[0]))
        insert_at += 2
    if name in GRIPPER_LINKS:
        colour = ("marker", MARKER_RGBA)
    has_visual = link.find("visual") is not None
    if not has_visual and name not in AUTHORED_GEOMETRY:
        for collision in link.findall("collision"):
            geometry = collision.find("geometry")
            shape = ET.tostring(geometry[0], encoding="unicode").strip()
            origin = collision.find("origin")
            visual = _visual(origin.get("xyz"), origin.get("rpy"), shape, *colour[::-1])
            link.insert(list(link).index(collision), visual)
    if name in FINGER_PAD_LINKS:
        for collision in link.findall("collision"):
            collision.append(
                ET.fromstring(
                    f'<drake:proximity_properties xmlns:drake="{DRAKE_NS}">'
                    "<drake:compliant_hydroelastic/>"
                    '<drake:hydroelastic_modulus value="1e6"/>'
                    '<drake:hunt_crossley_dissipation value="5"/>'
                    '<drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/>'
                    "</drake:proximity_properties>"
                )
            )


def _transmission(joint: str) -> ET.Element:
    return ET.fromstring(
        f'<transmission name="{joint}_transmission">'
        "<type>transmission_interface/SimpleTransmission</type>"
        f'<joint name="{joint}"><hardwareInterface>EffortJointInterface</hardwareInterface>'
        f'</joint><actuator name="{joint}_motor"><mechanicalReduction>1</mechanicalReduction>'
        "</actuator></transmission>"
    )


def _srdf_pairs(srdf: Path, links: set[str]) -> list[tuple[str, str]]:
    pairs = []
    for element in ET.parse(srdf).getroot().iter("disable_collisions"):
        a, b = element.get("link1"), element.get("link2")
        if a in links and b in links:
            pairs.append((a, b))
    return pairs


def make_model(reference: Path) -> str:
    """Returns the Drake-ready Baxter URDF text built from ``reference``."""
    ET.register_namespace("drake", DRAKE_NS)
    robot = ET.parse(reference / "baxter.urdf").getroot()
    for tag in ("gazebo", "transmission"):
        for element in robot.findall(tag):
            robot.remove(element)
    for link in robot.findall("link"):
        _rework_link(link)
    for joint in robot.findall("joint"):
        name = joint.get("name")
        if name in WELDED_AT:
            _weld(joint, WELDED_AT[name])
        elif name.startswith(WELDED_AT_ZERO_PREFIX) and joint.get("type") != "fixed":
            _weld(joint, 0.0)
        for mimic in joint.findall("mimic"):
            joint.remove(mimic)
    for joint in ARM_JOINTS + FINGER_JOINTS:
        robot.append(_transmission(joint))
    links = {link.get("name") for link in robot.findall("link")}
    for i, (a, b) in enumerate(_srdf_pairs(reference / "baxter_manipulation.srdf", links)):
        group = ET.SubElement(robot, f"{{{DRAKE_NS}}}collision_filter_group", name=f"srdf_{i}")
        ET.SubElement(group, f"{{{DRAKE_NS}}}member", link=a)
        ET.SubElement(group, f"{{{DRAKE_NS}}}member", link=b)
        ET.SubElement(group, f"{{{DRAKE_NS}}}ignored_collision_filter_group", name=f"srdf_{i}")
    ET.indent(robot, space="  ")
    header = (
        "<?xml version='1.0' encoding='utf-8'?>\n"
        "<!-- Generated by tools/make_baxter_model.py from the public Baxter URDF/SRDF\n"
        "     (Rethink Robotics, BSD license). Do not edit by hand. -->\n"
    )
    return header + ET.tostring(robot, encoding="unicode") + "\n"


def main() -> None:
    reference = Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_REFERENCE
    OUT.write_text(make_model(reference))
    print(f"wrote {OUT.relative_to(REPO)}")


if __name__ == "__main__":
    main()

"""What the agent has learned, kept in the agent file (``--agent FILE``, JSON).

Experiments read it and extend it: Experiment 2 (babble) adds the change thresholds a_c and
P_0(Bump | B); Experiment 4 (reach) updates P(Bump | B) to P_1 and adds the Naive Bayes
model trained on its outcomes; Experiments 5 and 6 (reach-avoid) use both. Each
contribution is recorded with the experiment, seed and graph that produced it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from pps_drake.files import unwritable, write_atomically
from pps_drake.learning.bump_table import BumpTable
from pps_drake.learning.naive_bayes import GaussianNaiveBayes

FORMAT = "pps_drake.agent"
FORMAT_VERSION = 1


# What an experiment may require of the agent file (``Knowledge.require``), and the
# experiment that learns it.
LEARNED_BY = {
    "thresholds": "babble",
    "naive_bayes": "reach",
    "grasp_practice": "grasp-reach",
    "grasp_opening": "grasp-openness",
    "grasp_wrist": "grasp-wrist",
}


class AgentFileError(ValueError):
    """An agent file that is unreadable, foreign, or lacks what an experiment needs."""


@dataclass
class Knowledge:
    thresholds: dict[str, float] = field(default_factory=dict)  # a_c per camera (Fig. 5)
    bump_table: BumpTable = field(default_factory=BumpTable)  # P(Bump | B), current
    p0: BumpTable | None = None  # P_0(Bump | B) as babbling left it (Fig. 6)
    naive_bayes: GaussianNaiveBayes | None = None  # eq. 11
    cameras: list[str] = field(default_factory=list)  # D feature order
    history: list[dict] = field(default_factory=list)  # experiments that contributed
    # The grasp paper's camera and skills, kept apart from the reach paper's cameras:
    # "practice" (where grasp-reach practised and which trials grasped), "thresholds" (a_c
    # of its RGB-D camera, when the practice's IOUs told change from noise),
    # "shift_thresholds" (the target centre's shift that marks a move, likewise),
    # "approach" (the approach model of learning.approach, from the practice's grasps),
    # "opening" (the adopted gripper opening, Experiment 1), "wrist" (the opening's learned
    # offset to the target's axis, grasp-wrist).
    grasp: dict = field(default_factory=dict)

    def has(self, what: str) -> bool:
        """Whether the agent has learned ``what`` (a key of LEARNED_BY)."""
        return {
            "thresholds": bool(self.thresholds),
            "naive_bayes": self.naive_bayes is not None,
            "grasp_practice": "practice" in self.grasp,
            "grasp_opening": "opening" in self.grasp,
            "grasp_wrist": "wrist" in self.grasp,
        }[what]

    def require(self, what: str, experiment: str, path: str | Path) -> None:
        """Raises AgentFileError naming the experiment to run first."""
        if not self.has(what):
            first = LEARNED_BY[what]
            ran = [h for h in self.history if h.get("experiment") == first]
            if ran:  # it ran, and learned nothing of this
                trials = sum(h.get("trials", h.get("edges", 0)) or 0 for h in ran)
                raise AgentFileError(
                    f"{path}: the agent has no {what.replace('_', ' ')} yet: "
                    f"`experiment {first}` ran ({trials} trials) but could not learn it "
                    f"from what it perceived; run {first} again with more --trials before "
                    f"{experiment}"
                )
            raise AgentFileError(
                f"{path}: the agent has no {what.replace('_', ' ')} yet; "
                f"run `pps-drake experiment {first}` with this --agent file before {experiment}"
            )

    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "thresholds": self.thresholds,
            "bump_table": self.bump_table.to_dict(),
            "p0": self.p0.to_dict() if self.p0 else None,
            "naive_bayes": self.naive_bayes.to_dict() if self.naive_bayes else None,
            "cameras": self.cameras,
            "history": self.history,
            "grasp": self.grasp,
        }

    def contribute(self, entry: dict) -> None:
        """Adds ``entry`` (experiment, seed, graph, ...) to the history; a run that is the
        last entry's again (rerun into the same --out) replaces it rather than counting twice."""
        same = ("experiment", "seed", "graph")
        if self.history and all(self.history[-1].get(k) == entry.get(k) for k in same):
            self.history[-1] = entry
        else:
            self.history.append(entry)

    def check_cameras(self, cameras, graph_path: str | Path, path: str | Path) -> None:
        """Raises AgentFileError when the agent learned with cameras other than ``cameras``
        (those of the graph at ``graph_path``): a reach agent's three cameras' thresholds
        mean nothing for the grasp scenario's one camera, and the other way round."""
        cameras = sorted(cameras)
        learned = [
            ("cameras", sorted(self.cameras)),
            ("thresholds", sorted(self.thresholds)),
            ("grasp.thresholds", sorted(self.grasp.get("thresholds") or {})),
        ]
        for key, names in learned:
            if key == "cameras" and names and names != cameras:
                foreign = names
            else:
                foreign = [c for c in names if c not in cameras]
            if foreign:
                raise AgentFileError(
                    f"{path}: key {key!r} names cameras {', '.join(names)}, but {graph_path} "
                    f"has {', '.join(cameras)}; this agent learned in another scenario: "
                    "use another --agent file for this one"
                )

    @classmethod
    def from_dict(cls, data: dict, path: str | Path = "agent file") -> Knowledge:
        if not isinstance(data, dict):
            raise AgentFileError(
                f"{path}: the JSON is {_kind(data)}, expected an object (an agent file "
                "written by `pps-drake experiment`)"
            )
        if data.get("format") != FORMAT:
            raise AgentFileError(
                f"{path}: key 'format' is {data.get('format')!r}, expected {FORMAT!r}"
            )
        if data.get("format_version") != FORMAT_VERSION:
            raise AgentFileError(f"{path}: key 'format_version' is {data.get('format_version')!r}")
        thresholds = _typed(data, "thresholds", dict, path, required=True)
        for camera, value in thresholds.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise AgentFileError(
                    f"{path}: key 'thresholds.{camera}' is {_kind(value)}, expected a number"
                )
        try:
            return cls(
                thresholds={str(k): float(v) for k, v in thresholds.items()},
                bump_table=BumpTable.from_dict(_typed(data, "bump_table", dict, path, True)),
                p0=BumpTable.from_dict(data["p0"]) if _typed(data, "p0", dict, path) else None,
                naive_bayes=GaussianNaiveBayes.from_dict(data["naive_bayes"])
                if _typed(data, "naive_bayes", dict, path)
                else None,
                cameras=[str(c) for c in _typed(data, "cameras", list, path) or []],
                history=list(_typed(data, "history", list, path) or []),
                grasp=dict(_typed(data, "grasp", dict, path) or {}),
            )
        except (AttributeError, KeyError, TypeError, ValueError) as e:
            raise AgentFileError(
                f"{path}: malformed agent file ({type(e).__name__}: {e})"
            ) from None


def _kind(value) -> str:
    """What a JSON value is, for messages ("a list", "the string 'x'", ...)."""
    if isinstance(value, str):
        return f"the string {value!r}"
    names = {dict: "an object", list: "a list", bool: "a boolean", type(None): "null"}
    return names.get(type(value), f"the number {value!r}")


def _typed(data: dict, key: str, kind: type, path, required: bool = False):
    """``data[key]`` if it is of ``kind``; None if absent or null (unless ``required``)."""
    if key not in data or (data[key] is None and not required):
        if required:
            raise AgentFileError(f"{path}: key {key!r} is missing; not a whole agent file")
        return None
    value = data[key]
    if not isinstance(value, kind):
        expected = {dict: "an object", list: "a list"}[kind]
        raise AgentFileError(f"{path}: key {key!r} is {_kind(value)}, expected {expected}")
    return value


def check_writable(path: str | Path) -> None:
    """Raises AgentFileError unless an agent file can be written at ``path``: checked before
    an experiment runs, so that its learning is not lost at the end."""
    path = Path(path)
    if path.is_dir():
        raise AgentFileError(f"{path}: is a directory; --agent names the agent file (JSON)")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise AgentFileError(
                    f"{path}: {parent} is a file, not a folder to hold the agent file"
                )
            break
    why = unwritable(path)
    if why:
        raise AgentFileError(f"{path}: the agent file {why}; --agent names one it can write")


def load_knowledge(path: str | Path, missing_ok: bool = False) -> Knowledge:
    """Reads an agent file; a missing one is a new agent when ``missing_ok``."""
    path = Path(path)
    check_writable(path)
    if not path.exists():
        if missing_ok:
            return Knowledge()
        raise AgentFileError(f"{path}: no such agent file")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise AgentFileError(f"{path}: not JSON ({e})") from None
    except (OSError, UnicodeDecodeError) as e:
        raise AgentFileError(f"{path}: cannot be read ({e})") from None
    return Knowledge.from_dict(data, path)


def save_knowledge(knowledge: Knowledge, path: str | Path) -> None:
    """Writes the agent file atomically."""
    write_atomically(Path(path), json.dumps(knowledge.to_dict(), indent=1, sort_keys=True))

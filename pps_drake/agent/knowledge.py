"""What the agent has learned, kept in the agent file (``--agent FILE``, JSON).

Experiments read it and extend it: Experiment 2 (babble) adds the change thresholds a_c and
P_0(Bump | B); Experiment 4 (reach) updates P(Bump | B) to P_1 and adds the Naive Bayes
model trained on its outcomes; Experiments 5 and 6 (reach-avoid) use both. Each
contribution is recorded with the experiment, seed and graph that produced it.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from pps_drake.agent.agent_file import (
    FORMAT,
    FORMAT_VERSION,
    AgentFileError,
    validate,
)
from pps_drake.files import unwritable, write_atomically
from pps_drake.learning.bump_table import BumpTable, features_of
from pps_drake.learning.naive_bayes import GaussianNaiveBayes

# What an experiment may require of the agent file (``Knowledge.require``), and the
# experiment that learns it.
LEARNED_BY = {
    "thresholds": "babble",
    "naive_bayes": "reach",
    "grasp_practice": "grasp-reach",
    "grasp_opening": "grasp-openness",
    "grasp_wrist": "grasp-wrist",
}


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
        from pps_drake.learning.features import SYNCHRONOUS, SYNCHRONOUS_COVER  # loads OpenCV

        beside = {SYNCHRONOUS, SYNCHRONOUS_COVER, *cameras}  # what a set B may name
        for key, table in [("bump_table", self.bump_table), ("p0", self.p0)]:
            for part, counts in (("moves", table.moves), ("bumps", table.bumps)) if table else ():
                for name in sorted(counts):
                    named = sorted(features_of(name) - beside)
                    if named:
                        raise AgentFileError(
                            f"{path}: key '{key}.{part}.{name}' names {', '.join(named)}, not "
                            f"a camera of {graph_path} ({', '.join(cameras)}); this agent "
                            "learned in another scenario: use another --agent file for this one"
                        )
        if self.naive_bayes is not None:
            # eq. 10's D features per camera: of 'cameras', or where the file names none, of
            # the graph's (which the agent then plans with)
            from pps_drake.learning.features import D_FEATURES

            width = self.naive_bayes.mean.shape[-1]
            if width != D_FEATURES * len(self.cameras or cameras):
                raise AgentFileError(
                    f"{path}: key 'naive_bayes.mean[0]' = a list of {width}: expected "
                    f"{D_FEATURES * len(cameras)} numbers, {D_FEATURES} per camera of "
                    f"{graph_path} ({', '.join(cameras)}); this agent learned in another "
                    "scenario: use another --agent file for this one"
                )

    @classmethod
    def from_dict(cls, data: dict, path: str | Path = "agent file") -> Knowledge:
        """The agent of an agent file's contents; AgentFileError names the key of the first
        value that is not what the agent could have learned (``validate``)."""
        validate(data, path)
        try:
            return cls(
                thresholds={str(k): float(v) for k, v in data["thresholds"].items()},
                bump_table=BumpTable.from_dict(data["bump_table"]),
                p0=BumpTable.from_dict(data["p0"]) if data.get("p0") else None,
                naive_bayes=GaussianNaiveBayes.from_dict(data["naive_bayes"])
                if data.get("naive_bayes")
                else None,
                cameras=list(data.get("cameras") or []),
                history=[dict(h) for h in data.get("history") or []],
                grasp=dict(data.get("grasp") or {}),
            )
        except (AttributeError, KeyError, TypeError, ValueError) as e:
            raise AgentFileError(
                f"{path}: malformed agent file ({type(e).__name__}: {e})"
            ) from None


def check_writable(path: str | Path) -> None:
    """Raises AgentFileError unless an agent file can be written at ``path``: checked before
    an experiment runs, so that its learning is not lost at the end. A file of several
    names (hard links) is refused: each name would take its own lock."""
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
    if path.is_file() and path.stat().st_nlink > 1:  # through a symbolic link too
        raise AgentFileError(
            f"{path}: the agent file has {path.stat().st_nlink} names (hard links); a run "
            "locks and rewrites one name, so two runs through two names would each keep "
            "their own agent; give it one name (copy it), or link it symbolically"
        )


class _RepeatedKey(ValueError):
    pass


def _without_repeats(pairs: list[tuple[str, object]]) -> dict:
    """A JSON object whose keys are all different (json keeps the last of repeated keys
    without a word)."""
    repeated = sorted(key for key, n in Counter(key for key, _ in pairs).items() if n > 1)
    if repeated:
        raise _RepeatedKey(f"the key {repeated[0]!r} appears more than once in one object")
    return dict(pairs)


def load_knowledge(path: str | Path, missing_ok: bool = False) -> Knowledge:
    """Reads an agent file; a missing one is a new agent when ``missing_ok``."""
    path = Path(path)
    check_writable(path)
    if not path.exists():
        if missing_ok:
            return Knowledge()
        raise AgentFileError(f"{path}: no such agent file")
    try:
        data = json.loads(path.read_text(), object_pairs_hook=_without_repeats)
    except (OSError, UnicodeDecodeError) as e:
        raise AgentFileError(f"{path}: cannot be read ({e})") from None
    except _RepeatedKey as e:
        raise AgentFileError(f"{path}: {e}; keep one") from None
    except ValueError as e:  # not JSON, or a number Python will not read (over 4300 digits)
        raise AgentFileError(f"{path}: not JSON ({e})") from None
    except RecursionError:
        raise AgentFileError(
            f"{path}: nested deeper than any agent file is (the JSON reader gave up)"
        ) from None
    return Knowledge.from_dict(data, path)


def save_knowledge(knowledge: Knowledge, path: str | Path) -> None:
    """Writes the agent file atomically, as standard JSON: the agent is checked first by the
    validator that reads it (``validate``), so that what is written can be read again and
    a NaN never reaches the file (AgentFileError names it; the file stays as it was)."""
    data = knowledge.to_dict()
    validate(data, path)
    write_atomically(Path(path), json.dumps(data, indent=1, sort_keys=True, allow_nan=False))

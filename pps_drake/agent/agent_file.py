"""The one validator of agent files (``validate``): every learned value within what it can be,
each failure an ``AgentFileError`` in one line naming the file, the key path, the value and
what it should be."""

from __future__ import annotations

import math
from pathlib import Path

from pps_drake.learning.bump_table import features_of
from pps_drake.learning.bump_table import key as set_key
from pps_drake.learning.naive_bayes import MODEL_LIMIT, VAR_FLOOR

FORMAT = "pps_drake.agent"
FORMAT_VERSION = 1
MAX_COUNT = 2**53  # the largest count a float holds exactly (agent files, pooled results)


class AgentFileError(ValueError):
    """An agent file that is unreadable, foreign, or lacks what an experiment needs."""


# The keys of an agent file (``Knowledge.to_dict``).
KEYS = (
    "format",
    "format_version",
    "thresholds",
    "bump_table",
    "p0",
    "naive_bayes",
    "cameras",
    "history",
    "grasp",
)


def validate(data, path: str | Path = "agent file") -> None:
    """Raises AgentFileError unless ``data`` is an agent file's contents as an experiment
    writes them: every learned value within what it can be, so that a bad value is named
    when the file is read (or about to be written), not met trials later. In one line: the
    file, the key path, the value and what it should be, e.g.
    ``agent.json: key 'thresholds.camera1' = nan: expected a number in (0, 1]``.

    Checked: the change thresholds a_c, IOUs (learning.events: an IOU below a_c is a
    persistent change) of the reach cameras and of the grasp camera, in (0, 1]; the grasp
    practice's centre-shift thresholds (scaled pixels), finite and not negative; the
    P(Bump | B) tables' counts, whole numbers not negative, with no more Bumps than moves
    in any set B; the Naive Bayes models' means (within +-1e100), variances (from the
    fit's floor 1e-6 to 1e100), prior (in [0, 1]) and temperature (from 1 to 1e100), means
    and variances of one shape (2, F), so that eq. 11 never overflows; the
    adopted opening (a fraction open, in [0, 1]) and the wrist's offset (finite); the
    history's entries, objects naming their experiment; and no NaN or infinity anywhere,
    which standard JSON cannot hold."""
    if not isinstance(data, dict):
        raise AgentFileError(
            f"{path}: the JSON is {_kind(data)}, expected an object (an agent file "
            "written by `pps-drake experiment`)"
        )
    if data.get("format") != FORMAT:
        raise AgentFileError(f"{path}: key 'format' is {data.get('format')!r}, expected {FORMAT!r}")
    version = data.get("format_version")
    if isinstance(version, bool) or version != FORMAT_VERSION:
        raise AgentFileError(
            f"{path}: key 'format_version' is {version!r}, expected {FORMAT_VERSION}"
        )
    unknown = sorted(set(data) - set(KEYS), key=str)
    if unknown:
        raise AgentFileError(
            f"{path}: key {unknown[0]!r} is not a key of an agent file (they are "
            f"{', '.join(KEYS)}); an experiment would drop it when it writes the agent back"
        )
    check = _Checker(path)
    thresholds = _typed(data, "thresholds", dict, path, required=True)
    check.per_camera("thresholds", thresholds, check.iou)
    check.bump_table("bump_table", _typed(data, "bump_table", dict, path, required=True))
    p0 = _typed(data, "p0", dict, path)
    if p0:
        check.bump_table("p0", p0)
    cameras = _typed(data, "cameras", list, path) or []
    for i, camera in enumerate(cameras):
        check.string(f"cameras[{i}]", camera)
    model = _typed(data, "naive_bayes", dict, path)
    if model:
        from pps_drake.learning.features import D_FEATURES  # here: it loads OpenCV

        # eq. 10's D features, so many per camera the agent learned with
        check.naive_bayes("naive_bayes", model, D_FEATURES * len(cameras) if cameras else None)
    for i, entry in enumerate(_typed(data, "history", list, path) or []):
        check.history_entry(f"history[{i}]", entry)
    grasp = _typed(data, "grasp", dict, path)
    if grasp:
        check.grasp(grasp)
    check.finite_everywhere("", data)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _finite(value) -> bool:
    """Whether a number is finite as a float (an integer too large for one is not)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _shown(value) -> str:
    """A value as a message shows it: a number as itself (nan, inf, -0.5), else its kind."""
    if isinstance(value, int) and not isinstance(value, bool) and not _finite(value):
        return f"an integer of {len(str(abs(value)))} digits"
    return repr(value) if _is_number(value) else _kind(value)


class _Checker:
    """The checks of ``validate``, each naming ``path`` and the key path of what it checks."""

    def __init__(self, path):
        self.path = path

    def fail(self, key: str, value, expected: str) -> None:
        raise AgentFileError(f"{self.path}: key {key!r} = {_shown(value)}: expected {expected}")

    def need(self, data: dict, key: str, part: str, expected: str):
        """``data[part]``, which the object at ``key`` must hold."""
        if part not in data:
            raise AgentFileError(f"{self.path}: key '{key}.{part}' is missing: expected {expected}")
        return data[part]

    def number(self, key, value, expected, ok=lambda v: True) -> None:
        if not _is_number(value) or not _finite(value) or not ok(value):
            self.fail(key, value, expected)

    def iou(self, key, value) -> None:
        """A change threshold a_c: an IOU (eq. 8), in (0, 1]."""
        self.number(key, value, "a number in (0, 1]", lambda v: 0 < v <= 1)

    def non_negative(self, key, value) -> None:
        self.number(key, value, "a finite number, 0 or more", lambda v: v >= 0)

    def fraction(self, key, value) -> None:
        self.number(key, value, "a number in [0, 1]", lambda v: 0 <= v <= 1)

    def positive(self, key, value) -> None:
        self.number(key, value, "a finite number above 0", lambda v: v > 0)

    def count(self, key, value) -> None:
        """A count of moves or Bumps: a whole number from 0 to MAX_COUNT, past which a
        float, and so P(Bump | B), no longer holds it exactly."""
        if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= MAX_COUNT:
            self.fail(key, value, f"a whole number from 0 to {MAX_COUNT}")

    def string(self, key, value) -> None:
        if not isinstance(value, str):
            self.fail(key, value, "a string")

    def object(self, key, value) -> dict:
        if not isinstance(value, dict):
            self.fail(key, value, "an object")
        return value

    def array(self, key, value) -> list:
        if not isinstance(value, list):
            self.fail(key, value, "a list")
        return value

    def per_camera(self, key, values: dict, check) -> None:
        for camera, value in self.object(key, values).items():
            check(f"{key}.{camera}", value)

    def only(self, key: str, data: dict, keys: tuple[str, ...]) -> None:
        """No key in the object at ``key`` but ``keys``: another would be dropped when the
        agent is written back."""
        unknown = sorted(set(data) - set(keys), key=str)
        if unknown:
            raise AgentFileError(
                f"{self.path}: key '{key}.{unknown[0]}' is not a key of {key} (they are "
                f"{', '.join(keys)}); an experiment would drop it when it writes the agent back"
            )

    def set_name(self, key: str, name: str) -> None:
        """A feature set B's name as ``bump_table.key`` writes it: its features sorted,
        each once, joined by '+' (``{}`` when empty); another spelling never matches a set."""
        parts = name.split("+") if name != "{}" else []
        if set_key(features_of(name)) != name or len(set(parts)) != len(parts):
            self.fail(key, name, f"a set named as {set_key(features_of(name))!r} is")

    def bump_table(self, key, table: dict) -> None:
        """P(Bump | B) counts: moves and Bumps per set B, no more Bumps than moves."""
        self.only(key, table, ("moves", "bumps"))
        moves = self.object(f"{key}.moves", table.get("moves", {}))
        bumps = self.object(f"{key}.bumps", table.get("bumps", {}))
        for name, n in moves.items():
            self.set_name(f"{key}.moves.{name}", name)
            self.count(f"{key}.moves.{name}", n)
        for name, b in bumps.items():
            self.set_name(f"{key}.bumps.{name}", name)
            self.count(f"{key}.bumps.{name}", b)
            n = moves.get(name, 0)
            if b > n:
                self.fail(
                    f"{key}.bumps.{name}",
                    b,
                    f"at most the moves of the same set ({key}.moves.{name} = {n}): "
                    "a move bumps once or not at all",
                )

    def naive_bayes(self, key, model: dict, features: int | None = None) -> None:
        """eq. 11's model: per-class means and variances (2 rows of F, F the same in each
        and ``features`` where given), prior, temperature."""
        self.only(key, model, ("mean", "var", "prior", "temperature"))
        width = features
        for part in ("mean", "var"):
            table = self.array(f"{key}.{part}", self.need(model, key, part, "2 lists of numbers"))
            if len(table) != 2:
                self.fail(f"{key}.{part}", table, "2 lists of numbers (no bump, bump)")
            for c, row in enumerate(table):
                row_key = f"{key}.{part}[{c}]"
                self.array(row_key, row)
                if width is None:
                    width = len(row)
                if not row or len(row) != width:
                    if features:
                        expected = f"{width} numbers, one per feature of the cameras in 'cameras'"
                    elif width:
                        expected = f"{width} numbers, one per feature as in {key}.mean[0]"
                    else:
                        expected = "one number per feature"
                    raise AgentFileError(
                        f"{self.path}: key {row_key!r} = a list of {len(row)}: expected {expected}"
                    )
                for f, value in enumerate(row):
                    if part == "var":  # a fit floors variances at VAR_FLOOR
                        self.within(f"{row_key}[{f}]", value, VAR_FLOOR, MODEL_LIMIT)
                    else:
                        self.within(f"{row_key}[{f}]", value, -MODEL_LIMIT, MODEL_LIMIT)
        self.fraction(f"{key}.prior", self.need(model, key, "prior", "a number in [0, 1]"))
        if "temperature" in model:  # fitted at 1 or more (fit_temperature); 1 is the paper's
            self.within(f"{key}.temperature", model["temperature"], 1, MODEL_LIMIT)

    def within(self, key, value, least: float, most: float) -> None:
        """A number from ``least`` to ``most``: what a Naive Bayes fit can give, and within
        which eq. 11 is computed without overflow."""
        self.number(
            key, value, f"a number from {least:g} to {most:g}", lambda v: least <= v <= most
        )

    def history_entry(self, key, entry) -> None:
        """An experiment's contribution: which experiment, at which seed, in which graph."""
        self.object(key, entry)
        experiment = self.need(entry, key, "experiment", "the experiment that contributed")
        self.string(f"{key}.experiment", experiment)
        if entry.get("seed") is not None:
            self.count(f"{key}.seed", entry["seed"])
        if entry.get("graph") is not None:
            self.string(f"{key}.graph", entry["graph"])
        for part in ("trials", "edges"):
            if entry.get(part) is not None:
                self.count(f"{key}.{part}", entry[part])

    def grasp(self, grasp: dict) -> None:
        """The grasp paper's skills (``Knowledge.grasp``), each as its experiment wrote it."""
        if grasp.get("thresholds") is not None:
            self.per_camera("grasp.thresholds", grasp["thresholds"], self.iou)
        if grasp.get("shift_thresholds") is not None:  # centre shifts, scaled pixels: not IOUs
            self.per_camera("grasp.shift_thresholds", grasp["shift_thresholds"], self.non_negative)
        if "practice" in grasp:
            practice = self.object("grasp.practice", grasp["practice"])
            out = self.need(practice, "grasp.practice", "out", "the practice's --out folder")
            self.string("grasp.practice.out", out)
            sources = self.need(practice, "grasp.practice", "sources", "a list of trials")
            seen: set[int] = set()
            for i, trial in enumerate(self.array("grasp.practice.sources", sources)):
                self.count(f"grasp.practice.sources[{i}]", trial)
                if trial in seen:  # a trial repeated would count its grasp twice
                    self.fail(f"grasp.practice.sources[{i}]", trial, "a trial not listed before")
                seen.add(trial)
        if grasp.get("approach") is not None:
            approach = self.object("grasp.approach", grasp["approach"])
            if "model" in approach:
                key = "grasp.approach"
                self.naive_bayes(f"{key}.model", self.object(f"{key}.model", approach["model"]))
                auc = self.need(approach, key, "held_out_auc", "a number in [0, 1]")
                self.fraction(f"{key}.held_out_auc", auc)
                for part in ("trials", "grasps"):
                    value = self.need(approach, key, part, "a whole number, 0 or more")
                    self.count(f"{key}.{part}", value)
        if "opening" in grasp:  # the adopted opening, a fraction of fully open
            self.fraction("grasp.opening", grasp["opening"])
        if "wrist" in grasp:
            wrist = self.object("grasp.wrist", grasp["wrist"])
            offset = self.need(wrist, "grasp.wrist", "offset", "a number (rad)")
            self.number("grasp.wrist.offset", offset, "a finite number (rad)")

    def finite_everywhere(self, key: str, value) -> None:
        """No NaN or infinity at any depth: standard JSON has neither."""
        if isinstance(value, float) and not math.isfinite(value):
            self.fail(key, value, "a finite number")
        elif isinstance(value, dict):
            for name, item in value.items():
                self.finite_everywhere(f"{key}.{name}" if key else str(name), item)
        elif isinstance(value, list):
            for i, item in enumerate(value):
                self.finite_everywhere(f"{key}[{i}]", item)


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
        raise AgentFileError(f"{path}: key {key!r} = {_shown(value)}: expected {expected}")
    return value

"""The graph file: one HDF5 file per PPS Graph, readable without this package.

Layout (``h5ls -r FILE`` shows it)::

    /                     attrs: format="pps_drake.graph", format_version, kind, seed,
                          scenario_yaml, settings (JSON), versions (JSON), dropped_edges,
                          digest, complete
    /q                    (N, 7) float64   joint vectors q_i (rad)
    /edges                (E, 2) int64     directed edges (i, j)
    /cameras/NAME/rgb     (N, H, W, 3) uint8
    /cameras/NAME/gripper (N, H, W) bool   G(n_i, c)
    /cameras/NAME/robot   (N, H, W) bool   R(n_i, c)
    /cameras/NAME/swept   (E, H, W) bool   G(e_ij, c) (absent in a graph built with swept none)
    /cameras/NAME/moments (E, H, W) uint16 the parts of each move that covered each pixel
                                           (optional; graphs built before it lack it)
    /cameras/NAME/arm_moments (E, H, W) uint16  the same for the rest of the robot
                                           (optional; build-graph --arm-moments)
    /cameras/NAME/depth, hand_centre, finger   depth cameras only (finger: optional)

Files are written to a temporary name and renamed, so a file at the final path is whole; the
digest stored in it is checked on load.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import h5py
import numpy as np
import yaml

from pps_drake.files import replaced_atomically
from pps_drake.graph.pps_graph import KINDS, CameraPercepts, GraphInfo, PpsGraph

FORMAT = "pps_drake.graph"
FORMAT_VERSION = 1
_ARRAYS = ("rgb", "gripper", "robot")
_DEPTH_ARRAYS = ("depth", "hand_centre")
_OPTIONAL_ARRAYS = ("swept", "finger", "moments", "arm_moments")


_MISSING = object()


class GraphFileError(ValueError):
    """A graph file that is truncated, foreign, mismatched or otherwise unusable."""


def _dataset(group: h5py.Group, name: str, data: np.ndarray) -> None:
    chunks = (1, *data.shape[1:]) if data.ndim >= 3 and len(data) else None
    group.create_dataset(
        name,
        data=data,
        chunks=chunks,
        compression="gzip" if data.ndim >= 3 else None,
        compression_opts=4 if data.ndim >= 3 else None,
        track_times=False,
    )


def save_graph(graph: PpsGraph, path: str | Path) -> str:
    """Writes ``graph`` to ``path`` atomically; returns its digest."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    digest = graph.digest()
    with replaced_atomically(path) as tmp:
        with h5py.File(tmp, "w", track_order=True) as f:
            info = graph.info
            f.attrs.update(
                {
                    "format": FORMAT,
                    "format_version": FORMAT_VERSION,
                    "kind": info.kind,
                    "seed": info.seed,
                    "scenario_yaml": info.scenario_yaml,
                    "settings": json.dumps(info.settings, sort_keys=True),
                    "versions": json.dumps(info.versions, sort_keys=True),
                    "dropped_edges": info.dropped_edges,
                    "sampled": json.dumps(info.sampled, sort_keys=True),
                    "digest": digest,
                    "info_digest": info_digest(info),
                }
            )
            _dataset(f, "q", graph.q)
            _dataset(f, "edges", graph.edges)
            cameras = f.create_group("cameras", track_order=True)
            for name in sorted(graph.cameras):
                percepts = graph.cameras[name]
                group = cameras.create_group(name)
                for key in _ARRAYS:
                    _dataset(group, key, getattr(percepts, key))
                if percepts.depth is not None:
                    for key in _DEPTH_ARRAYS:
                        _dataset(group, key, getattr(percepts, key))
                for key in _OPTIONAL_ARRAYS:
                    if getattr(percepts, key) is not None:
                        _dataset(group, key, getattr(percepts, key))
            f.attrs["complete"] = True
    return digest


def _require(f: h5py.File, key: str, path: Path):
    if key not in f.attrs:
        raise GraphFileError(f"{path}: attribute {key!r} is missing; not a whole pps_drake graph")
    return f.attrs[key]


def _unreadable(error: OSError) -> str:
    """Why HDF5 could not open a file, from its message: cut short (HDF5's "truncated
    file": a copy or a build that did not finish), held by a writer, or not HDF5."""
    text = str(error).lower()
    if "truncated file" in text:
        return "it is cut short (a copy or a build that did not finish): copy it again"
    if "unable to lock" in text or "file locking" in text:
        return "another process has it open for writing"
    return "truncated or foreign"


def load_graph(path: str | Path, verify: bool = True, need_edges: bool = True) -> PpsGraph:
    """Reads a graph file; raises GraphFileError naming the file and what is wrong: also a
    graph with no edges, which no experiment can move along, unless ``need_edges`` is false."""
    path = Path(path)
    if path.is_dir():
        raise GraphFileError(f"{path}: is a directory, not a graph file (.h5 from build-graph)")
    if not path.exists():
        if path.is_symlink():
            raise GraphFileError(f"{path}: a symbolic link to no file (or a loop of links)")
        raise GraphFileError(f"{path}: no such graph file")
    if not path.is_file():  # a device, a FIFO, a socket
        raise GraphFileError(f"{path}: is not a regular file, so not a graph file (.h5)")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise GraphFileError(f"{path}: not a readable HDF5 file ({e}); {_unreadable(e)}") from None
    with f:
        if f.attrs.get("format") != FORMAT:
            raise GraphFileError(
                f"{path}: attribute 'format' is {f.attrs.get('format')!r}, expected {FORMAT!r}"
            )
        version = _attribute(f, "format_version", path, int, "a whole number")
        if version != FORMAT_VERSION:
            raise GraphFileError(
                f"{path}: format_version {version}, this pps_drake reads {FORMAT_VERSION}"
            )
        if not f.attrs.get("complete", False):
            raise GraphFileError(f"{path}: the file was not finished")
        kind = str(_require(f, "kind", path))
        if kind not in KINDS:
            raise GraphFileError(f"{path}: attribute 'kind' is {kind!r}, expected one of {KINDS}")
        try:
            q = f["q"][()]
            edges = f["edges"][()]
            cameras = {}
            for name, group in f["cameras"].items():
                arrays = {key: group[key][()] for key in _ARRAYS} | {"swept": None}
                if "depth" in group:
                    arrays.update({key: group[key][()] for key in _DEPTH_ARRAYS})
                arrays.update({key: group[key][()] for key in _OPTIONAL_ARRAYS if key in group})
                cameras[name] = CameraPercepts(**arrays)
        except (KeyError, OSError, ValueError) as e:
            raise GraphFileError(f"{path}: damaged or incomplete data ({e})") from None
        info = GraphInfo(
            kind=kind,
            seed=_attribute(f, "seed", path, int, "a whole number"),
            scenario_yaml=_attribute(f, "scenario_yaml", path, str, "the scenario's YAML"),
            settings=_attribute(f, "settings", path, _json_object, "a JSON object"),
            versions=_attribute(f, "versions", path, _json_object, "a JSON object"),
            dropped_edges=_attribute(f, "dropped_edges", path, int, "a whole number", 0),
            sampled=_attribute(f, "sampled", path, _json_object, "a JSON object", {}),
        )
        stored_digest = str(_require(f, "digest", path))
        stored_info = f.attrs.get("info_digest")  # graphs written before it have none
    graph = PpsGraph(q=q, edges=edges, cameras=cameras, info=info)
    _check_shapes(graph, path)
    if need_edges and not graph.num_edges:
        raise GraphFileError(
            f"{path}: the graph has {graph.num_nodes} nodes and no edges, so nothing can move "
            "along it; build it again with more nodes (build-graph --nodes) or a larger --radius"
        )
    if verify and graph.digest() != stored_digest:
        raise GraphFileError(
            f"{path}: contents do not match the stored digest; the file is damaged"
        )
    if verify and stored_info is not None and str(stored_info) != info_digest(info):
        raise GraphFileError(
            f"{path}: its attributes (the scenario, settings, versions) do not match their "
            "stored digest; the file was edited or damaged: build it again"
        )
    if verify:
        _check_camera_names(graph, path)
    return graph


def _check_camera_names(graph: PpsGraph, path: Path) -> None:
    """Each cameras/NAME group is a camera of the graph's own scenario. The digest covers
    the percepts, not the names they are filed under (``PpsGraph.digest``, which agents and
    run folders record, stays as it was), so a renamed group would load under the old
    digest and fail later, in the workcell. Read from the scenario's YAML nodes (no tags
    resolved, no models loaded); a scenario that does not parse is named where it is read."""
    try:
        root = yaml.compose(graph.info.scenario_yaml)
    except (yaml.YAMLError, RecursionError):
        return
    if not isinstance(root, yaml.MappingNode):
        return
    for key, value in root.value:
        if key.value == "cameras" and isinstance(value, yaml.MappingNode):
            names = sorted(str(k.value) for k, _ in value.value)
            strays = sorted(set(graph.cameras) - set(names))
            if strays:
                raise GraphFileError(
                    f"{path}: cameras/{strays[0]} is not a camera of the graph's scenario "
                    f"({', '.join(names)}); the file was edited or damaged: build it again"
                )


def info_digest(info: GraphInfo) -> str:
    """SHA-256 of how the graph was made (``GraphInfo``: kind, seed, the scenario's text,
    settings, versions, the build's counts), kept beside the data's digest so that an
    attribute edited in the file is found out. Not part of ``PpsGraph.digest``, the graph's
    identity, which agents and run folders record."""
    fields = {
        "kind": info.kind,
        "seed": info.seed,
        "scenario_yaml": info.scenario_yaml,
        "settings": info.settings,
        "versions": info.versions,
        "dropped_edges": info.dropped_edges,
        "sampled": info.sampled,
    }
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()


def _json_object(text) -> dict:
    value = json.loads(text)
    if not isinstance(value, dict):
        raise ValueError(f"a JSON {type(value).__name__}")
    return value


def _attribute(f: h5py.File, key: str, path: Path, parse, expected: str, default=_MISSING):
    """Attribute ``key`` read by ``parse``; GraphFileError naming it when it is missing
    (without a ``default``) or ``parse`` refuses it."""
    if key not in f.attrs and default is not _MISSING:
        return default
    value = _require(f, key, path)
    if isinstance(value, np.generic):
        value = value.item()
    try:
        if parse is int and not isinstance(value, int | str):
            raise TypeError(type(value).__name__)
        if parse is str and not isinstance(value, str):
            raise TypeError(type(value).__name__)
        return parse(value)
    except (TypeError, ValueError, RecursionError) as e:
        shown = repr(value) if len(repr(value)) < 60 else repr(value)[:57] + "..."
        raise GraphFileError(
            f"{path}: attribute {key!r} is {shown} ({e}); expected {expected}"
        ) from None


def _check_shapes(graph: PpsGraph, path: Path) -> None:
    n, e = graph.num_nodes, graph.num_edges
    if graph.q.ndim != 2 or graph.edges.shape != (e, 2):
        raise GraphFileError(f"{path}: 'q' or 'edges' has the wrong shape")
    if e and (graph.edges.min() < 0 or graph.edges.max() >= n):
        raise GraphFileError(f"{path}: 'edges' names nodes outside 0..{n - 1}")
    for name, percepts in graph.cameras.items():
        for key in ("rgb", "gripper", "robot"):
            rows = len(getattr(percepts, key))
            if rows != n:
                raise GraphFileError(
                    f"{path}: cameras/{name}/{key} has {rows} rows, expected {n} nodes"
                )
        for key in ("hand_centre", "finger"):
            array = getattr(percepts, key)
            if array is not None and array.shape != (n, 3):
                raise GraphFileError(
                    f"{path}: cameras/{name}/{key} has shape {array.shape}, expected ({n}, 3)"
                )
        if percepts.swept is None:
            continue
        if len(percepts.swept) != e:
            raise GraphFileError(
                f"{path}: cameras/{name}/swept has {len(percepts.swept)} rows, expected {e} edges"
            )
        for key in ("moments", "arm_moments"):
            array = getattr(percepts, key)
            if array is not None and array.shape != percepts.swept.shape:
                raise GraphFileError(
                    f"{path}: cameras/{name}/{key} has shape {array.shape}, expected "
                    f"{percepts.swept.shape} like swept"
                )


def graph_summary(path: str | Path) -> dict:
    """A graph file's kind, seed, settings, sampling counts, digest, node and edge counts,
    read from its attributes and shapes (for reports); for a graph of RGB-D percepts also
    its ``graph.statistics`` (the graph loaded for them)."""
    path = Path(path)
    summary = _attributes(path)
    if summary.pop("depth"):
        from pps_drake.graph.statistics import graph_statistics

        summary["statistics"] = graph_statistics(load_graph(path, verify=False, need_edges=False))
    return summary


def graph_digest(path: str | Path) -> str:
    """A finished graph file's recorded digest, from its attributes alone."""
    return _attributes(Path(path))["digest"]


def _attributes(path: Path) -> dict:
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT or not f.attrs.get("complete", False):
                raise GraphFileError(f"{path}: not a finished pps_drake graph file")
            cameras = f.get("cameras", {})
            return {
                "depth": any("hand_centre" in cameras[c] for c in cameras),
                "kind": str(f.attrs["kind"]),
                "seed": int(f.attrs["seed"]),
                "settings": json.loads(f.attrs["settings"]),
                "sampled": json.loads(f.attrs.get("sampled", "{}")),
                "digest": str(f.attrs["digest"]),
                "nodes": int(f["q"].shape[0]),
                "edges": int(f["edges"].shape[0]),
                "bytes": path.stat().st_size,
            }
    except (OSError, KeyError) as e:
        raise GraphFileError(f"{path}: not a readable pps_drake graph file ({e})") from None

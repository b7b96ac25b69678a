import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture(scope="session")
def learning_graph_file(tmp_path_factory):
    """The reach scenario's Learning Graph, built once per test session (about 20 s)."""
    from pps_drake.graph.build import BuildSettings, build_graph
    from pps_drake.workcell.scenario import LoadScenario

    path = tmp_path_factory.mktemp("graphs") / "learning.h5"
    build_graph(LoadScenario("reach"), BuildSettings(kind="learning"), path, progress=False)
    return path

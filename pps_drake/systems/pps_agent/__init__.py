"""The PPS agent, a Drake system (``agent.PpsAgent``), its behaviours (``babble``, ``reach``,
``grasp``) over one state (``state``)."""

from pps_drake.systems.pps_agent.agent import PpsAgent
from pps_drake.systems.pps_agent.state import DECISION_PERIOD, EdgeRecord, Memory, Task

__all__ = ["DECISION_PERIOD", "EdgeRecord", "Memory", "PpsAgent", "Task"]

"""The agent's plan as typed steps: ``Step``, the base of every behaviour's own steps
(``babble.BabbleStep``, ``reach.ReachStep``, ``grasp.GraspStep``), and the steps every
behaviour shares, which the System carries out itself (``system.PpsAgent._do``): find out
where the arm is, move, and wait at a sync point for the experimenter.

A step is a small frozen dataclass; ``Memory.queue`` holds them in order, and the System
dispatches on a step's type, never on a name."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Step:
    """One step of the agent's plan."""


@dataclass(frozen=True)
class Locate(Step):
    """Proprioception: the agent's node is the one nearest its measured joint angles."""


@dataclass(frozen=True)
class Move(Step):
    """Move along an edge of the graph to ``node`` (linear in joint space)."""

    node: int


@dataclass(frozen=True, eq=False)
class MoveQ(Step):
    """Move to the configuration ``q``, off the graph's nodes; without ``settle``, the next
    step comes as the command arrives, the arm still moving."""

    q: np.ndarray
    settle: bool = True


@dataclass(frozen=True)
class Sync(Step):
    """A sync point: the agent waits one decision while the experimenter acts."""

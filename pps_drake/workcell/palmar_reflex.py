"""The Palmar reflex (grasp paper §I, reach paper §I.D.b): when something touches the palm,
the hand closes, and it stays closed until the agent lets go."""

from __future__ import annotations

import enum

from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem


class ReflexMode(enum.IntEnum):
    ARMED = 0  # the agent's opening command passes through; a beam break closes the hand
    CLOSED = 1  # the hand is held closed whatever the agent commands
    RELEASED = 2  # ungrasped: the hand follows the agent, the reflex waits for a clear beam


class PalmarReflex(LeafSystem):
    """Closes the gripper when the beam breaks, keeps it closed, and reopens it only on an
    explicit ungrasp command.

    After an ungrasp the reflex stays off until the beam is clear again, so that an object
    still between the opening fingers does not re-trigger it at once (infants' reflex, too,
    does not fire while the hand is letting go).

    Inputs: ``opening_command`` ([0, 1], 1 = fully open), ``ungrasp`` (> 0.5 means let go;
    unconnected means 0), ``beam_broken`` (> 0.5 means broken).
    Outputs: ``opening`` (the command the gripper receives), ``closed`` ([1.] while the reflex
    holds the hand closed). The mode is discrete state updated every ``period`` seconds.
    """

    def __init__(self, period: float = 0.005):
        super().__init__()
        self._command = self.DeclareVectorInputPort("opening_command", 1)
        self._ungrasp = self.DeclareVectorInputPort("ungrasp", 1)
        self._beam = self.DeclareVectorInputPort("beam_broken", 1)
        self._mode = self.DeclareDiscreteState([float(ReflexMode.ARMED)])
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "opening",
            1,
            self._calc_opening,
            prerequisites_of_calc={self.xd_ticket()}
            | {self.input_port_ticket(self._command.get_index())},
        )
        self.DeclareVectorOutputPort(
            "closed", 1, self._calc_closed, prerequisites_of_calc={self.xd_ticket()}
        )

    def mode(self, context: Context) -> ReflexMode:
        return ReflexMode(int(context.get_discrete_state(self._mode).GetAtIndex(0)))

    def _ungrasp_requested(self, context: Context) -> bool:
        return self._ungrasp.HasValue(context) and self._ungrasp.Eval(context)[0] > 0.5

    def _update(self, context: Context, state: DiscreteValues) -> None:
        mode = self.mode(context)
        beam = self._beam.Eval(context)[0] > 0.5
        ungrasp = self._ungrasp_requested(context)
        if mode == ReflexMode.ARMED and beam and not ungrasp:
            mode = ReflexMode.CLOSED
        elif mode == ReflexMode.CLOSED and ungrasp:
            mode = ReflexMode.RELEASED
        elif mode == ReflexMode.RELEASED and not beam and not ungrasp:
            mode = ReflexMode.ARMED
        state.get_mutable_vector(self._mode).SetAtIndex(0, float(mode))

    def _calc_opening(self, context: Context, output: BasicVector) -> None:
        if self.mode(context) == ReflexMode.CLOSED:
            output.SetAtIndex(0, 0.0)
        else:
            output.SetAtIndex(0, min(max(self._command.Eval(context)[0], 0.0), 1.0))

    def _calc_closed(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, 1.0 if self.mode(context) == ReflexMode.CLOSED else 0.0)

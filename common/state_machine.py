"""A state machine as a transition table, as h11 keeps its own: ``(state, event) -> state``, with
typed events; an event the table does not allow in the current state raises :class:`LocalError`."""

from __future__ import annotations

from enum import Enum
from typing import Generic, Mapping, TypeVar

from common.errors import LocalError

S = TypeVar("S", bound=Enum)
E = TypeVar("E", bound=Enum)


class StateMachine(Generic[S, E]):
    """``table``: every allowed (state, event) and the state it leads to; ``state``: the initial one."""

    def __init__(self, table: Mapping[tuple[S, E], S], state: S) -> None:
        self.table = table
        self.state = state

    def fire(self, event: E) -> S:
        """Take ``event``; return the state it left."""
        try:
            new = self.table[(self.state, event)]
        except KeyError:
            raise LocalError(f"{event.name} is not allowed in state {self.state.name}") from None
        old, self.state = self.state, new
        return old

    def allows(self, event: E) -> bool:
        return (self.state, event) in self.table

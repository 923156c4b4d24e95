"""Plays one one-vs-one game over two MAVLink links: the paper's game, the team runner's special case.

:class:`GameRunner` is :class:`~perimeter_mav.runner.team_runner.TeamRunner` with one defender and one
intruder, the players of a one-vs-one scenario (``defender`` and ``intruder``): the same rooms, the same loop;
its result is the one-vs-one :class:`~perimeter_mav.records.GameResult` (docs/runner.md, "Result JSON"),
with the team record's keys beside. From arming on the supervisor watches both vehicles: an unexpected
disarm or mode change ends the game (``vehicle_disarmed`` / ``mode_changed``), the other vehicle is held,
the result is written.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from perimeter_mav.link.vehicle_link import VehicleLink
from perimeter_mav.records import GameResult
from perimeter_mav.runner.abort import AbortAction
from perimeter_mav.runner.actuation import FenceError
from perimeter_mav.runner.mux import Attachment
from perimeter_mav.runner.session import SessionError
from perimeter_mav.runner.team_results import duel_result
from perimeter_mav.runner.team_runner import TeamRunner
from perimeter_mav.runner.timebase import TimebaseFactory
from perimeter_mav.scenario import Scenario
from perimeter_mav.team_scenario import team_from_scenario
from perimeter_mav.telemetry.base import Recorder

__all__ = ["Attachment", "FenceError", "GameRunner", "SessionError"]


class GameRunner:
    """One one-vs-one game over two links (see the module docstring)."""

    def __init__(
        self,
        scenario: Scenario,
        defender: VehicleLink,
        intruder: VehicleLink,
        *,
        lockstep: bool = False,
        recorder: Recorder | None = None,
        log: Callable[[str], None] = print,
        warn: Callable[[str], None] | None = None,
        center: tuple[float, float, float] | None = None,
        attachments: Sequence[Attachment] = (),
        timebase: TimebaseFactory | None = None,
        preflight: bool = True,
        on_abort: AbortAction = "hold",
    ) -> None:
        """Set up both players; nothing is sent before :meth:`run` (arguments as TeamRunner's)."""
        self.scenario = scenario
        self.team = TeamRunner(
            team_from_scenario(scenario),
            {"defender": defender, "intruder": intruder},
            lockstep=lockstep,
            recorder=recorder,
            log=log,
            warn=warn,
            center=center,
            attachments=attachments,
            timebase=timebase,
            preflight=preflight,
            on_abort=on_abort,
        )

    def run(self) -> GameResult:
        """Connect, start, play, hold; always returns a result (with ``error`` if it did not finish)."""
        team = self.team
        outcome, failure = team.run()
        return duel_result(team.ts, team.record(outcome, failure), outcome, failure, lockstep=team.lockstep)

"""Errors of the mission runtime, each failure typed by the stage it happened in (``Stage``)."""

from __future__ import annotations

import enum

from cograsp.runtime.errors import CograspError


class Stage(enum.StrEnum):
    """Where a mission or a demo stopped: the bounded stages (each with a work or time budget) and the states.

    ``START_PLACES``: the demo's choice of the robots' start places (``approach.parking_places``);
    ``TWIN_START``: the demo waiting for the twin; ``DECISION``: ranking and verifying pairs (the planner's region
    growth and NLP are budgeted inside it by ``PlannerOptions``); ``APPROACH_PLANNING``: one base's approach or
    retreat path (``approach.plan_approach``); ``MISSION``: the mission's states after the decision (moving);
    ``WAIT_FOR_SYSTEM``: the mission waiting for the mocap and the drivers."""

    @classmethod
    def of_state(cls, state: str) -> Stage:
        """The stage a mission state belongs to (``cograsp.runtime.mission.executive.STATES``)."""
        if state in ("init", "wait_for_system"):
            return cls.WAIT_FOR_SYSTEM
        if state in ("situation", "candidates", "ranking", "verify"):
            return cls.DECISION
        return cls.MISSION

    START_PLACES = "start_places"
    TWIN_START = "twin_start"
    WAIT_FOR_SYSTEM = "wait_for_system"
    DECISION = "decision"
    APPROACH_PLANNING = "approach_planning"
    MISSION = "mission"


class MissionError(CograspError, RuntimeError):
    """The mission cannot go on (with the reason and, where one exists, the option to change)."""


class StageError(MissionError):
    """A stage failed; ``stage`` (a :class:`Stage`) says which, the message why."""

    stage: Stage = Stage.MISSION

    def __init__(self, message: str, stage: Stage | None = None):
        super().__init__(message)
        if stage is not None:
            self.stage = stage


class BudgetExceeded(StageError):
    """A stage spent its budget: ``unit`` (``"s"`` for its time limit, else the work it counts: ``grid_cells``,
    ``regions_grown``, ``solves``, ``approaches``), ``used`` of ``limit``."""

    def __init__(self, message: str, stage: Stage, unit: str, used: float, limit: float):
        super().__init__(message, stage)
        self.unit, self.used, self.limit = unit, used, limit

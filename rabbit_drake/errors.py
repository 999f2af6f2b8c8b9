"""The package's errors for its users' mistakes (standard library only: the CLI imports it first)."""

from __future__ import annotations


class ArgumentError(ValueError):
    """A bad argument of a public function: ``argument`` names it, ``why`` says what is wrong and what
    is valid; the message is "ARGUMENT WHY" ("workers must be an integer >= 1, got 0"). The CLI says
    it in the words of its option ("--workers must be ...")."""

    def __init__(self, argument: str, why: str):
        super().__init__(f"{argument} {why}")
        self.argument = argument
        self.why = why


class RobotError(ArgumentError):
    """A robot description that cannot be used (a `Biped`): ``argument`` names the part ("joint 'knee'",
    "actuated", "phase"), ``why`` says what is wrong with it; the message, one line, is "ROBOT: ARGUMENT
    WHY" ("five-link.urdf: joint 'knee' turns about (1, 0, 0), out of the sagittal plane (x-z)")."""

    def __init__(self, robot: str, argument: str, why: str):
        ValueError.__init__(self, f"{robot}: {argument} {why}")
        self.robot = robot
        self.argument = argument
        self.why = why


__all__ = ["ArgumentError", "RobotError"]

import fcntl
import os
import shutil

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

# Modules whose module fixture is one long computation (the paper's experiments through `rabbit-drake
# reproduce`, about 45 CPU s on 2 worker processes; the tutorial notebook in a kernel, about 10 s).
# They run first: with `--dist worksteal` each pytest-xdist worker starts on a contiguous half of the
# collection, so these start at once instead of at the end of a worker's share, where one long item
# would leave the other worker idle. The order within each module is kept.
LONG_MODULE_FIXTURES = ("test_experiments.py", "test_tutorial.py")


def pytest_collection_modifyitems(items):
    def first(item):
        name = item.path.name
        return LONG_MODULE_FIXTURES.index(name) if name in LONG_MODULE_FIXTURES else len(LONG_MODULE_FIXTURES)

    items.sort(key=first)  # stable: every other test keeps its place


@pytest.fixture(scope="session")
def wgk_model():
    from rabbit_drake.model import RabbitModel
    from rabbit_drake.params import RabbitParams

    return RabbitModel(RabbitParams.wgk2003())


@pytest.fixture(scope="session")
def run_once(tmp_path_factory):
    """run_once(name, make): the directory in which make(directory) ran, once per test session.

    A module fixture runs once in each pytest-xdist worker that runs one of the module's tests, and
    work stealing may split a module between the workers. The workers of a session share one
    directory here: the first to ask for `name` runs make while any other waits for it, then reads
    what it wrote. Without xdist this is a fresh temporary directory.
    """

    def run(name, make):
        if os.environ.get("PYTEST_XDIST_WORKER") is None:
            where = tmp_path_factory.mktemp(name)
            make(where)
            return where
        shared = tmp_path_factory.getbasetemp().parent  # the session's, above the workers' own
        where, done = shared / name, shared / f"{name}.done"
        with open(shared / f"{name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file is closed
            if not done.exists():
                shutil.rmtree(where, ignore_errors=True)  # what a failed attempt left
                where.mkdir()
                make(where)
                done.touch()
        return where

    return run


@pytest.fixture
def stance_check_torques(monkeypatch):
    """(checked, acting): per step count, the torques the plant's check where an integrator step
    starts used first in that step, and those the stance witness first saw (where the integrator
    step starts, after every update of the instant: the torques that then act)."""
    from rabbit_drake.plant import RabbitPlant
    from rabbit_drake.walking import StepRecord

    checked, acting = {}, {}
    check, margins = RabbitPlant._check_start, RabbitPlant._check_margins

    def step_of(context):
        return int(context.get_discrete_state(0).GetAtIndex(StepRecord.STEP_COUNT))

    def recording_check(self, context, discrete_state):
        checked.setdefault(step_of(context), self.get_u_input_port().Eval(context).copy())
        return check(self, context, discrete_state)

    def recording_margins(self, context):
        acting.setdefault(step_of(context), self.get_u_input_port().Eval(context).copy())
        return margins(self, context)

    monkeypatch.setattr(RabbitPlant, "_check_start", recording_check)
    monkeypatch.setattr(RabbitPlant, "_check_margins", recording_margins)
    return checked, acting

import shutil
from pathlib import Path

import pytest

from .datafiles import small_dataset


def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", help="also run the long DEM tests")
    parser.addoption("--benchmarks", action="store_true",
                     help="collect tests/benchmarks (timed with --benchmark-enable)")


def pytest_ignore_collect(collection_path, config):
    # the benchmarks time CVXPY and Clarabel set-ups for minutes: opt-in
    if "benchmarks" in collection_path.parts and not config.getoption("--benchmarks"):
        return True
    return None


def pytest_collection_modifyitems(config, items):
    no_liggghts = shutil.which("liggghts") is None
    for item in items:
        if "slow" in item.keywords and not config.getoption("--run-slow"):
            item.add_marker(pytest.mark.skip(reason="long DEM run: pass --run-slow"))
        if "liggghts" in item.keywords and no_liggghts:
            item.add_marker(pytest.mark.skip(reason="the liggghts binary is not installed"))


@pytest.fixture(scope="session")
def small_dir(tmp_path_factory) -> Path:
    """A folder holding the 80-sphere dataset (tests/datafiles.small_dataset) as ``small/``,
    saved once per test run; copy it before changing it."""
    root = tmp_path_factory.mktemp("data")
    small_dataset().save(root / "small")
    return root


@pytest.fixture(scope="session")
def small_folder(small_dir) -> Path:
    """The saved 80-sphere dataset folder (shared: copy it before changing it)."""
    return small_dir / "small"

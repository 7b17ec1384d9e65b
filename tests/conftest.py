import shutil

import pytest


def pytest_addoption(parser):
    parser.addoption("--run-slow", action="store_true", help="also run the long DEM tests")


def pytest_collection_modifyitems(config, items):
    no_liggghts = shutil.which("liggghts") is None
    for item in items:
        if "slow" in item.keywords and not config.getoption("--run-slow"):
            item.add_marker(pytest.mark.skip(reason="long DEM run: pass --run-slow"))
        if "liggghts" in item.keywords and no_liggghts:
            item.add_marker(pytest.mark.skip(reason="the liggghts binary is not installed"))

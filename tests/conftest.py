from pathlib import Path

import pytest

from helpers import PAPER


@pytest.fixture(scope="session")
def paper_path() -> Path:
    return PAPER


@pytest.fixture(scope="session")
def paper():
    from vibrobowl import config

    return config.load(PAPER)

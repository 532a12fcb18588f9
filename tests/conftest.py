import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session", autouse=True)
def quiet_warp():
    import warp as wp

    wp.config.quiet = True
    wp.init()
    yield

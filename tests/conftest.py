import warnings

import pytest

warnings.filterwarnings("ignore", message=".*Event support is experimental.*")


@pytest.fixture
def tmp_out(tmp_path):
    return str(tmp_path / "out")

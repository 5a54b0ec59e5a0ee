import pytest
from tec_doubles import FakeClock  # tests/drivers is on the path (pytest rootdir import)


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()

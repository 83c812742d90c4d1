import pytest

from sca_gym import ICub, MeshChecker


@pytest.fixture(scope="session")
def robot() -> ICub:
    return ICub()


@pytest.fixture(scope="session")
def checker(robot) -> MeshChecker:
    return MeshChecker(robot)


@pytest.fixture(scope="session")
def boundary(robot):
    from sca_gym import Boundary

    return Boundary.load(robot=robot)

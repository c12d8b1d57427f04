"""Fixtures shared by the test modules."""

import pytest


@pytest.fixture(scope="module")
def ray_local():
    """A local Ray instance of 2 CPUs, one per test module, shut down after it."""
    import ray

    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()

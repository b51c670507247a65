"""Shared fixtures."""
import os

import pytest


@pytest.fixture(scope="session")
def ray_local():
    """One local Ray with 2 CPUs for the whole test session (starting Ray takes seconds); its GCS address."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray
    ray.init(num_cpus=2, include_dashboard=False, object_store_memory=150 * 2 ** 20, logging_level="WARNING")
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()

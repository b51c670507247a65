"""Shared fixtures."""
import os

import pytest


@pytest.fixture(scope="session")
def ray_local():
    """One local Ray with 2 CPUs for the whole test session (starting Ray takes seconds); its GCS address."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    from hsp_lib.rl.raysession import start_local
    start_local(2)  # retried where a loaded machine misses Ray's fixed raylet start-up wait
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()

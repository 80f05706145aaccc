import os
import tempfile  # noqa: E402

os.environ.setdefault("MUJOCO_GL", "egl")
# Caches the package writes (the plug-in stage's image tokens) go to a temporary folder, not ~/.cache.
os.environ["XDG_CACHE_HOME"] = tempfile.mkdtemp(prefix="deco-test-cache-")


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


# Under pytest-xdist (the README's `-n auto`) each worker takes its share of the cores, so that workers
# running torch side by side do not oversubscribe them; the processes tests start inherit it.
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
_THREADS = max(1, min(2, _cores() // _WORKERS))
if _WORKERS > 1:
    os.environ.setdefault("OMP_NUM_THREADS", str(_THREADS))

import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(min(_THREADS, torch.get_num_threads()))


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """`-n auto`: a worker per core, at most 4 (each holds torch, MuJoCo and its own fixtures' data)."""
    return max(1, min(4, _cores()))


@pytest.fixture
def seed() -> int:
    torch.manual_seed(0)
    return 0

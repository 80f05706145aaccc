import os
import tempfile  # noqa: E402

os.environ.setdefault("MUJOCO_GL", "egl")
# Caches the package writes (the plug-in stage's image tokens) go to a temporary folder, not ~/.cache.
os.environ["XDG_CACHE_HOME"] = tempfile.mkdtemp(prefix="deco-test-cache-")

import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(min(2, torch.get_num_threads()))


@pytest.fixture
def seed() -> int:
    torch.manual_seed(0)
    return 0

"""LeRobot 0.4.4 itself as a test peer: it reads a dataset we wrote, we read one it wrote, frame by frame.

LeRobot decodes video with torchcodec, which loads FFmpeg's shared libraries by their plain sonames
(libavutil.so.60, ...). PyAV's wheel ships the same FFmpeg under hashed names, so the LeRobot side runs in
a subprocess whose library path holds links with the plain names (`ffmpeg_links`). Installed by CI from
requirements/test-peers.txt (see the README's "Test" section).
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from deco.constants import ACTION, OBS_STATE, tactile_key
from deco.data import LeRobotWriter, open_dataset
from deco.data.synthetic import synthetic_episode

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("lerobot") is None,
    reason="lerobot is not installed (pip install --no-deps -r requirements/test-peers.txt)",
)

FPS = 10
H, W = 48, 64


def ffmpeg_links(tmp: Path) -> str:
    """A folder of links libavutil.so.60 -> PyAV's libavutil-<hash>.so.60.x (and the other FFmpeg
    libraries); returns the library path that lets torchcodec find them."""
    import av

    libs = Path(av.__file__).resolve().parent.parent / "av.libs"
    links = tmp / "ffmpeg"
    links.mkdir(exist_ok=True)
    pattern = re.compile(
        r"^(lib(?:avutil|avcodec|avformat|avdevice|avfilter|swscale|swresample))-[0-9a-f]+\.so\.(\d+)"
    )
    for f in libs.iterdir() if libs.is_dir() else []:
        m = pattern.match(f.name)
        if m and not (links / f"{m.group(1)}.so.{m.group(2)}").exists():
            (links / f"{m.group(1)}.so.{m.group(2)}").symlink_to(f)
    return os.pathsep.join([str(links), str(libs), os.environ.get("LD_LIBRARY_PATH", "")])


def run_lerobot(script: str, tmp: Path) -> None:
    env = {**os.environ, "LD_LIBRARY_PATH": ffmpeg_links(tmp), "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    env["HF_LEROBOT_HOME"] = str(tmp / "hf")
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-4000:]


READ_OURS = """
import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset
ds = LeRobotDataset("local/ours", root={root!r}, video_backend="torchcodec",
                    delta_timestamps={{"action": [i / {fps} for i in range(4)]}})
out = {{k: [] for k in ("left", "right", "state", "action", "tactile", "pad", "task")}}
for i in range(len(ds)):
    item = ds[i]
    out["left"].append((item["observation.images.left"].numpy() * 255).round().astype(np.uint8))
    out["right"].append((item["observation.images.right"].numpy() * 255).round().astype(np.uint8))
    out["state"].append(item["observation.state"].numpy())
    out["action"].append(item["action"].numpy())
    out["pad"].append(item["action_is_pad"].numpy())
    out["tactile"].append(item["observation.tactile.left"].numpy())
    out["task"].append(item["task"])
np.savez({npz!r}, **{{k: np.stack(v) for k, v in out.items()}})
"""


def test_lerobot_reads_every_frame_of_a_dataset_we_wrote(tmp_path):
    eps = [synthetic_episode(n, height=H, width=W, seed=i, task_index=i) for i, n in enumerate([5, 7, 3])]
    root = tmp_path / "ours"
    with LeRobotWriter(root, fps=FPS, tasks=["wipe", "stack", "pour"]) as w:
        for e in eps:
            w.add_episode(**e, task=e["task_index"])
    npz = tmp_path / "lerobot_view.npz"
    run_lerobot(READ_OURS.format(root=str(root), fps=FPS, npz=str(npz)), tmp_path)
    got = np.load(npz)
    ours = open_dataset(root)
    i = 0
    for ep, e in enumerate(eps):
        arrays = ours.episode_arrays(ep)
        n = len(e["state"])
        for f in range(n):
            views = ours.read_images(ep, f)
            for cam in ("left", "right"):  # the same video, decoded by torchcodec and by us
                np.testing.assert_array_equal(got[cam][i].transpose(1, 2, 0), views[cam], err_msg=f"{ep} {f}")
            np.testing.assert_array_equal(got["state"][i], arrays[OBS_STATE][f])
            np.testing.assert_array_equal(got["tactile"][i], arrays[tactile_key("left")][f])
            steps = np.minimum(np.arange(f, f + 4), n - 1)  # LeRobot pads a chunk with the last action
            np.testing.assert_array_equal(got["action"][i], arrays[ACTION][steps])
            assert got["pad"][i].tolist() == (np.arange(f, f + 4) >= n).tolist()
            assert got["task"][i] == ["wipe", "stack", "pour"][ep]
            i += 1
    assert i == len(got["state"])


WRITE_THEIRS = """
import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset
data = np.load({npz!r})
features = {{
    "observation.images.top": {{"dtype": "video", "shape": ({h}, {w}, 3), "names": ["height", "width", "channels"]}},
    "observation.state": {{"dtype": "float32", "shape": (6,), "names": ["a", "b", "c", "d", "e", "f"]}},
    "action": {{"dtype": "float32", "shape": (6,), "names": ["a", "b", "c", "d", "e", "f"]}},
    "observation.tactile.finger": {{"dtype": "float32", "shape": (16,), "names": None}},
}}
ds = LeRobotDataset.create("local/theirs", fps={fps}, features=features, root={root!r}, robot_type="so100",
                           use_videos=True)
start = 0
for n, task in zip(data["lengths"], ["wipe", "stack"]):
    for f in range(start, start + n):
        ds.add_frame({{"observation.images.top": data["images"][f], "observation.state": data["state"][f],
                      "action": data["action"][f], "observation.tactile.finger": data["tactile"][f],
                      "task": task}})
    ds.save_episode()
    start += n
ds.finalize()
check = LeRobotDataset("local/theirs", root={root!r}, video_backend="torchcodec")
frames = [(check[i]["observation.images.top"].numpy() * 255).round().astype(np.uint8) for i in range(len(check))]
np.save({decoded!r}, np.stack(frames))
"""


def test_we_read_every_frame_of_a_dataset_lerobot_wrote(tmp_path):
    lengths = [6, 4]
    rng = np.random.default_rng(0)
    e = synthetic_episode(sum(lengths), height=H, width=W, seed=3)
    data = {
        "lengths": np.array(lengths),
        "images": e["images"]["left"],
        "state": rng.normal(size=(sum(lengths), 6)).astype(np.float32),
        "action": rng.normal(size=(sum(lengths), 6)).astype(np.float32),
        "tactile": rng.integers(0, 4096, (sum(lengths), 16)).astype(np.float32),
    }
    np.savez(tmp_path / "in.npz", **data)
    root, decoded = tmp_path / "theirs", tmp_path / "decoded.npy"
    script = WRITE_THEIRS.format(
        npz=str(tmp_path / "in.npz"), h=H, w=W, fps=FPS, root=str(root), decoded=str(decoded)
    )
    run_lerobot(script, tmp_path)
    theirs = np.load(decoded)
    src = open_dataset(root)
    assert src.episode_lengths == lengths and src.cameras == ("top",) and src.tactile_sensors == ("finger",)
    assert src.task_names == ["wipe", "stack"] and src.fps == FPS and src.robot_type == "so100"
    info = json.loads((root / "meta/info.json").read_text())
    assert info["features"]["observation.images.top"]["info"]["video.codec"] == "av1"
    i = 0
    for ep, n in enumerate(lengths):
        arrays = src.episode_arrays(ep)
        for f in range(n):
            np.testing.assert_array_equal(arrays[OBS_STATE][f], data["state"][i])
            np.testing.assert_array_equal(arrays[ACTION][f], data["action"][i])
            np.testing.assert_array_equal(arrays[tactile_key("finger")][f], data["tactile"][i])
            top = src.read_images(ep, f)["top"]
            np.testing.assert_array_equal(top, theirs[i].transpose(1, 2, 0), err_msg=f"{ep} {f}")
            i += 1


def test_datasets_reads_our_png_parquet_as_images(tmp_path):
    import datasets
    from PIL import Image

    e = synthetic_episode(3, height=H, width=W)
    with LeRobotWriter(tmp_path / "png", fps=FPS, video=False) as w:
        w.add_episode(**e)
    files = [str(p) for p in sorted((tmp_path / "png/data").rglob("*.parquet"))]
    ds = datasets.load_dataset("parquet", data_files=files, split="train", cache_dir=str(tmp_path / "hf"))
    assert isinstance(ds.features["observation.images.left"], datasets.Image)
    item = ds[2]
    assert isinstance(item["observation.images.left"], Image.Image)
    np.testing.assert_array_equal(np.asarray(item["observation.images.right"]), e["images"]["right"][2])
    np.testing.assert_array_equal(np.asarray(item["observation.state"], dtype=np.float32), e["state"][2])

"""Chunk dataset: padding at episode ends, split, transforms, augmentation, workers, task weights."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch

from deco.constants import ACTION, ACTION_IS_PAD, OBS_STATE, TASK_INDEX, image_key, tactile_key
from deco.data import ChunkDataset, DatasetError, open_dataset, split_episodes
from deco.data.deco50 import tactile_path
from deco.data.synthetic import write_synthetic_deco50
from deco.data.transforms import augment_views, letterbox, prepare_image, resize

LENGTHS = [6, 9, 4]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("chunks") / "ds"
    written = write_synthetic_deco50(root, LENGTHS, tasks=[0, 1, 1], height=24, width=40)
    return open_dataset(root), written


def test_item_shapes_and_padding_at_episode_end(dataset):
    src, written = dataset
    ds = ChunkDataset(src, [0, 1, 2], chunk_size=5, image_size=(32, 32))
    assert len(ds) == sum(LENGTHS)
    item = ds[6 + 7]  # episode 1, frame 7 of 9: two real steps, three padded
    assert item[image_key("left")].shape == (3, 32, 32) and item[image_key("left")].dtype == torch.uint8
    assert item[OBS_STATE].dtype == torch.float32 and item[OBS_STATE].shape == (28,)
    assert item[tactile_key("right")].shape == (1062,) and item[tactile_key("right")].dtype == torch.float32
    assert item[ACTION].shape == (5, 28) and item[ACTION_IS_PAD].dtype == torch.bool
    assert item[ACTION_IS_PAD].tolist() == [False, False, True, True, True]
    action = written[1]["action"]
    np.testing.assert_array_equal(
        item[ACTION].numpy(), np.stack([action[7], action[8], action[8], action[8], action[8]])
    )
    np.testing.assert_array_equal(item[OBS_STATE].numpy(), written[1]["state"][7])
    np.testing.assert_array_equal(
        item[tactile_key("right")].numpy(), written[1]["tactile"]["right"][7]
    )  # raw
    assert int(item[TASK_INDEX]) == 1 and item[TASK_INDEX].shape == ()
    assert int(item["episode_index"]) == 1 and int(item["frame_index"]) == 7
    first = ds[0]
    assert not first[ACTION_IS_PAD].any()
    np.testing.assert_array_equal(first[ACTION].numpy(), written[0]["action"][:5])
    last = ds[len(ds) - 1]  # the last frame of the last episode: only itself is real
    assert last[ACTION_IS_PAD].tolist() == [False, True, True, True, True]


def test_tactile_read_per_sample_equals_in_memory(dataset):
    src, _ = dataset
    a = ChunkDataset(src, [1], 4, image_size=(16, 16), tactile_in_memory=True)
    b = ChunkDataset(src, [1], 4, image_size=(16, 16), tactile_in_memory=False)
    for i in (0, 5, 8):
        for s in ("left", "right"):
            torch.testing.assert_close(a[i][tactile_key(s)], b[i][tactile_key(s)], rtol=0, atol=0)


def test_split_is_deterministic_disjoint_and_by_episode(dataset):
    train, val = split_episodes(20, 0.1, seed=42)
    assert (train, val) == split_episodes(20, 0.1, seed=42)
    assert len(val) == 2 and not set(train) & set(val) and sorted(train + val) == list(range(20))
    assert split_episodes(20, 0.1, seed=1) != (train, val)
    assert split_episodes(1, 0.5) == ([0], [])
    assert split_episodes(5, 0.0) == ([0, 1, 2, 3, 4], [])
    assert len(split_episodes(3, 0.9)[0]) == 1
    src, _ = dataset
    train, val = split_episodes(src.num_episodes, 0.34, seed=0)
    ds = ChunkDataset(src, train, 3, image_size=(16, 16))
    seen = {int(ds[i]["episode_index"]) for i in range(len(ds))}
    assert seen == set(train) and not seen & set(val)


def test_letterbox_and_resize():
    img = np.full((48, 64, 3), 200, dtype=np.uint8)
    out = letterbox(img, (32, 32))
    assert out.shape == (32, 32, 3)
    assert (out[:4] == 128).all() and (out[-4:] == 128).all()  # 64x48 -> 32x24, 4 rows of grey each side
    assert (out[4:28] == 200).all()
    assert (resize(img, (32, 32)) == 200).all()
    tall = letterbox(np.zeros((64, 16, 3), np.uint8), (32, 32))
    assert (tall[:, :12] == 128).all() and (tall[:, 12:20] == 0).all()


def test_fitting_matches_pil_bilinear_and_takes_flipped_views():
    """The fit (PyTorch's antialiased uint8 bilinear kernel) is PIL's BILINEAR resize within 2 grey levels,
    comes back as contiguous uint8 CHW (prepare_chw) or as a writable HWC view of it, and takes the views
    camera code makes (BGR -> RGB by [..., ::-1], read-only buffers)."""
    from PIL import Image

    from deco.data.transforms import prepare_chw

    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:240, 0:320]
    smooth = np.stack([128 + 100 * np.sin(xx / 7), 128 + 100 * np.cos(yy / 5), xx % 256], -1).astype(np.uint8)
    for img in (rng.integers(0, 256, (240, 320, 3), dtype=np.uint8), smooth):
        for size in ((192, 256), (96, 128), (37, 61), (300, 400)):
            pil = np.asarray(Image.fromarray(img).resize(size[::-1], Image.BILINEAR)).astype(int)
            ours = resize(img, size)
            assert ours.shape == (*size, 3) and ours.flags.writeable
            diff = np.abs(ours.astype(int) - pil)
            assert diff.max() <= 2 and diff.mean() < 0.1, (size, diff.max(), diff.mean())
    chw = prepare_chw(smooth, (96, 96))
    assert chw.dtype == torch.uint8 and chw.shape == (3, 96, 96) and chw.is_contiguous()
    np.testing.assert_array_equal(chw.permute(1, 2, 0).numpy(), letterbox(smooth, (96, 96)))
    bgr = np.ascontiguousarray(smooth[..., ::-1])
    np.testing.assert_array_equal(letterbox(bgr[..., ::-1], (64, 64)), letterbox(smooth, (64, 64)))
    frozen = smooth.copy()
    frozen.flags.writeable = False
    assert torch.equal(prepare_chw(frozen, (64, 64), "resize"), prepare_chw(smooth, (64, 64), "resize"))


@pytest.mark.parametrize("shape", [(480, 640), (720, 1280), (37, 61), (121, 160)])
def test_jpeg_decode_is_pils_draft_decode_and_falls_back_to_pil(shape, tmp_path):
    """JPEGs decode through simplejpeg at the DCT scale PIL's draft mode picks, to the same pixels; a CMYK
    JPEG (which simplejpeg refuses) and a PNG go through PIL; a truncated JPEG is a corrupt image."""
    import io

    from PIL import Image

    from deco.data.images import decode_image

    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.stack([128 + 100 * np.sin(xx / 9), 128 + 90 * np.cos(yy / 6), (xx + yy) % 256], -1).astype(
        np.uint8
    )
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, "JPEG", quality=90)
    jpg = buf.getvalue()
    for fit, mode in (((256, 256), "letterbox"), ((96, 128), "letterbox"), ((30, 40), "resize"), (None, "")):
        with Image.open(io.BytesIO(jpg)) as im:
            if fit is not None:
                th, tw = fit
                s = min(th / h, tw / w) if mode == "letterbox" else None
                need = (int(np.ceil(w * s)), int(np.ceil(h * s))) if s is not None else (tw, th)
                if need[0] < w and need[1] < h:
                    im.draft("RGB", need)
            pil = np.asarray(im.convert("RGB"))
        want = pil if fit is None else prepare_image(pil, fit, mode)
        got = decode_image(jpg, 0, 0, fit=fit, fit_mode=mode or "letterbox")
        np.testing.assert_array_equal(got, want)
    cmyk = io.BytesIO()
    Image.fromarray(img).convert("CMYK").save(cmyk, "JPEG")
    assert decode_image(cmyk.getvalue(), 0, 0).shape == (h, w, 3)
    png = tmp_path / "frame.png"
    Image.fromarray(img).save(png)
    np.testing.assert_array_equal(decode_image(png, 0, 0), img)
    with pytest.raises(DatasetError, match="corrupt image"):
        decode_image(jpg[: len(jpg) // 2], "episode_000003", 7)
    with pytest.raises(DatasetError, match="missing image file"):
        decode_image(tmp_path / "none.jpg", 0, 0)


def test_augmentation_same_for_all_views_and_reproducible(dataset):
    views = torch.stack([torch.full((3, 16, 16), 100, dtype=torch.uint8)] * 2)
    views[:, 0, 4:8, 4:8] = 250
    outs = [augment_views(views, torch.Generator().manual_seed(s)) for s in range(20)]
    assert all(torch.equal(o[0], o[1]) for o in outs)  # identical views stay identical
    assert sum(not torch.equal(o, views) for o in outs) >= 10  # p(no change) = 0.25
    assert all(o.dtype == torch.uint8 for o in outs)

    src, _ = dataset
    ds = ChunkDataset(src, [0], 3, image_size=(24, 24), augment=True, seed=7)
    plain = ChunkDataset(src, [0], 3, image_size=(24, 24))
    a, b = ds[2], ds[2]
    assert torch.equal(a[image_key("left")], b[image_key("left")])
    changed = [not torch.equal(ds[i][image_key("left")], plain[i][image_key("left")]) for i in range(6)]
    assert any(changed)
    epochs = []
    for e in range(4):
        ds.set_epoch(e)
        epochs.append(ds[2][image_key("right")])
    assert any(not torch.equal(epochs[0], x) for x in epochs[1:])
    torch.testing.assert_close(a[OBS_STATE], plain[2][OBS_STATE])  # only images are augmented


def test_dataloader_workers_and_pickling(dataset):
    src, _ = dataset
    ds = ChunkDataset(src, [0, 1, 2], 4, image_size=(16, 16))
    ds[0]  # open handles in the parent first: workers must not inherit them
    clone = pickle.loads(pickle.dumps(ds))
    torch.testing.assert_close(clone[3][ACTION], ds[3][ACTION])
    loader = torch.utils.data.DataLoader(ds, batch_size=5, num_workers=2, shuffle=False)
    batches = list(loader)
    frames = torch.cat([b["frame_index"] for b in batches])
    assert frames.tolist() == [f for n in LENGTHS for f in range(n)]
    assert batches[0][image_key("left")].shape == (5, 3, 16, 16)


def test_sample_weights(dataset):
    src, _ = dataset
    ds = ChunkDataset(src, [0, 1, 2], 2, image_size=(16, 16))
    w = ds.sample_weights({0: 1.0, 1: 3.0})
    assert w.shape == (len(ds),)
    p = w / w.sum()
    assert p[:6].sum().item() == pytest.approx(0.25) and p[6:].sum().item() == pytest.approx(0.75)
    with pytest.raises(ValueError, match="no weight for tasks \\[1\\]"):
        ds.sample_weights({0: 1.0})


def test_contact_events_are_changes_of_the_pads_sum_widened_within_each_episode(dataset):
    src, written = dataset
    ds = ChunkDataset(src, [0, 1, 2], 2, image_size=(16, 16))
    totals = [
        sum(written[e]["tactile"][s].sum(axis=1).astype(np.float64) for s in ("left", "right"))
        for e in range(3)
    ]
    change = float(np.median(np.abs(np.diff(totals[1]))))
    expected = [np.abs(np.diff(t, prepend=t[:1])) > change for t in totals]  # the first frame: never
    assert not any(e[0] for e in expected)
    np.testing.assert_array_equal(ds.contact_events(change), np.concatenate(expected))
    # no change counts: every frame is an event where the sum moves at all; a huge one finds none
    assert ds.contact_events(1e12).sum() == 0
    # widened by `margin` frames either side, never across an episode's end
    for margin in (1, 2, 5):  # 5: wider than the shortest episode (4 frames)
        mask = ds.contact_events(change, margin=margin)
        assert mask.shape == (len(ds),)
        for e, (lo, n) in enumerate(zip(np.cumsum([0, *LENGTHS[:-1]]), LENGTHS)):
            near = np.array([expected[e][max(0, i - margin) : i + margin + 1].any() for i in range(n)])
            np.testing.assert_array_equal(mask[lo : lo + n], near)
    # read per sample or held in memory, the same events
    per_sample = ChunkDataset(src, [0, 1, 2], 2, image_size=(16, 16), tactile_in_memory=False)
    np.testing.assert_array_equal(per_sample.contact_events(change, 5), mask)


def test_bad_episode_at_construction(tmp_path):
    root = tmp_path / "ds"
    write_synthetic_deco50(root, [3, 3], height=16, width=16)
    np.save(tactile_path(root / "episode_000001", 1, "left"), np.zeros(10, np.float32))
    with pytest.raises(DatasetError, match="expected 1062 taxels"):
        ChunkDataset(open_dataset(root), [0, 1], 2, image_size=(16, 16), tactile_in_memory=True)
    src = open_dataset(root, skip_bad=True)  # reads every episode's arrays: the bad one is left out
    assert src.episode_names == ["episode_000000"] and "episode_000001" in str(src.skipped[0])
    ds = ChunkDataset(src, [0], 2, image_size=(16, 16), tactile_in_memory=True)
    assert ds.episodes == [0] and len(ds) == 3


def test_reduced_jpeg_decode_matches_full_decode(tmp_path):
    from deco.data.deco50 import write_episode
    from deco.data.synthetic import synthetic_episode

    ep = synthetic_episode(2, height=240, width=320)
    write_episode(tmp_path / "e", **ep)
    src = open_dataset(tmp_path / "e")
    full = src.read_images(0, 1)["left"]
    fast = src.read_images(0, 1, fit=(64, 64))["left"]
    assert fast.shape[0] < full.shape[0]  # decoded at reduced scale
    a, b = letterbox(full, (64, 64)).astype(float), letterbox(fast, (64, 64)).astype(float)
    assert 10 * np.log10(255**2 / max(np.mean((a - b) ** 2), 1e-9)) > 40
    assert src.read_images(0, 1, fit=(240, 320))["left"].shape == (240, 320, 3)

"""The dataset training reads: one sample per frame, with the action chunk that starts there.

Sample i of a `ChunkDataset` is frame f of episode e (in the order of `episodes`):

    observation.images.<cam>   uint8 [3,H,W]   letterboxed (grey 128) or resized; augmented if asked
    observation.state          float32 [S]
    observation.tactile.<s>    float32 [K]     raw values (the Normalizer scales them on the device), or
                               uint8 [3,h,w]   for a source's `tactile_images` (GelSight-like sensors)
    task_index                 int64 []
    action                     float32 [T,A]   frames f .. f+T-1, past the end padded with the last action
    action_is_pad              bool [T]        True on the padded steps
    episode_index, frame_index int64 []

With `obs_horizon` To > 1 (Diffusion Policy's observation horizon), images, state and taxels are the To
frames f-To+1 .. f stacked on a new dim 1 ([To,3,H,W], [To,S], [To,K]); before the episode's start the
first frame repeats. Augmentation draws one set of parameters for all of them.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from deco.constants import ACTION, ACTION_IS_PAD, OBS_STATE, TASK_INDEX, image_key, tactile_key
from deco.data.errors import DatasetError, SkippedEpisode
from deco.data.source import EpisodeSource
from deco.data.transforms import ResizeMode, augment_views, check_resize_mode, prepare_chw, prepare_image

TACTILE_MEMORY_LIMIT = 4 * 1024**3  # bytes: above this, taxels are read per sample instead of held


def split_episodes(
    num_episodes: int, val_fraction: float = 0.1, seed: int = 42
) -> tuple[list[int], list[int]]:
    """Deterministic train/validation split by episode: disjoint, sorted, at least one training episode.

    The validation set has round(val_fraction * num_episodes) episodes (at least one when val_fraction > 0
    and there are two or more episodes); it is empty when val_fraction == 0.
    """
    if num_episodes < 1:
        raise ValueError(f"need at least one episode to split, got {num_episodes}")
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
    n_val = 0
    if val_fraction > 0 and num_episodes > 1:
        n_val = min(num_episodes - 1, max(1, round(val_fraction * num_episodes)))
    order = np.random.default_rng(seed).permutation(num_episodes)
    return sorted(int(i) for i in order[n_val:]), sorted(int(i) for i in order[:n_val])


class ChunkDataset(torch.utils.data.Dataset):
    """Every frame of `episodes` of `source`, as training samples (see the module docstring).

    State, action and task arrays of the episodes are loaded once, at construction; taxels too while
    they fit in `TACTILE_MEMORY_LIMIT` (as uint16 when they are integers, as raw sensors report them),
    otherwise they are read per sample. Images are decoded per sample by the source, whose decoders are
    opened per worker process. Augmentation draws from a generator seeded by (seed, epoch, index), so a
    sample's augmentation is reproducible; call `set_epoch` before each epoch (with non-persistent
    workers, or persistent ones re-created per epoch) to vary it.
    """

    def __init__(
        self,
        source: EpisodeSource,
        episodes: Sequence[int],
        chunk_size: int,
        *,
        image_size: tuple[int, int] = (256, 256),
        resize: ResizeMode = "letterbox",
        augment: bool = False,
        seed: int = 0,
        tactile_in_memory: bool | None = None,
        obs_horizon: int = 1,
        tactile_image_size: tuple[int, int] | None = None,
    ) -> None:
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
        if obs_horizon < 1:
            raise ValueError(f"obs_horizon must be >= 1, got {obs_horizon}")
        self.obs_horizon = obs_horizon
        self.tactile_image_size = None if tactile_image_size is None else tuple(tactile_image_size)
        check_resize_mode(resize)
        bad = [e for e in episodes if not 0 <= e < source.num_episodes]
        if bad:
            raise ValueError(f"episodes {bad[:5]} out of range: the dataset has {source.num_episodes}")
        self.source = source
        self.chunk_size = chunk_size
        self.image_size = tuple(image_size)
        self.resize = resize
        self.augment = augment
        self.seed = seed
        self.epoch = 0
        self.skipped: list[SkippedEpisode] = []
        taxel_bytes = sum(source.taxels.values()) * 4 * sum(source.episode_lengths[e] for e in episodes)
        self.tactile_in_memory = (
            taxel_bytes <= TACTILE_MEMORY_LIMIT if tactile_in_memory is None else tactile_in_memory
        )
        self.episodes: list[int] = []
        self._state: list[np.ndarray] = []
        self._action: list[np.ndarray] = []
        self._task: list[np.ndarray] = []
        self._tactile: list[dict[str, np.ndarray]] = []
        for ep in episodes:
            try:
                arrays = source.episode_arrays(ep)
            except DatasetError as err:
                if not source.skip_bad:
                    raise
                self.skipped.append(SkippedEpisode(source.episode_names[ep], str(err)))
                continue
            self.episodes.append(int(ep))
            self._state.append(arrays[OBS_STATE])
            self._action.append(arrays[ACTION])
            self._task.append(arrays[TASK_INDEX])
            if self.tactile_in_memory:
                self._tactile.append({s: _compact(arrays[tactile_key(s)]) for s in source.tactile_sensors})
        if not self.episodes:
            raise ValueError("no episodes to sample from")
        lengths = np.array([len(s) for s in self._state])
        self._ends = np.cumsum(lengths)  # sample i is in episode position searchsorted(ends, i, "right")
        self._starts = self._ends - lengths

    def __len__(self) -> int:
        return int(self._ends[-1])

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def contact_events(self, change: float, margin: int = 0) -> np.ndarray:
        """[len(self)] bool: whether sample i's frame is a contact event, a frame where what the pads feel
        changes: their summed reading (every taxel of every sensor, raw units) differs by more than
        `change` from the previous frame's (an episode's first frame is not one: a resting sensor's offset is
        not a touch); or whether it lies within
        `margin` frames of one in its episode. Touching, a rise in force, letting go are events; holding
        or sliding at a steady force is not."""
        if not self.source.tactile_sensors:
            raise ValueError("the dataset has no tactile sensors: there is no contact to find")
        masks = []
        for pos, ep in enumerate(self.episodes):
            if self.tactile_in_memory:
                taxels = list(self._tactile[pos].values())
            else:
                arrays = self.source.episode_arrays(ep)
                taxels = [arrays[tactile_key(s)] for s in self.source.tactile_sensors]
            total = sum(t.reshape(len(t), -1).astype(np.float64).sum(axis=1) for t in taxels)
            events = np.abs(np.diff(total, prepend=total[:1])) > change
            if margin and events.any():  # widened by `margin` frames either side, within the episode
                kernel = np.ones(2 * margin + 1, dtype=np.int64)
                near = np.convolve(events.astype(np.int64), kernel, mode="full")
                events = near[margin : margin + len(events)] > 0
            masks.append(events)
        return np.concatenate(masks)

    def locate(self, index: int) -> tuple[int, int]:
        """(position in `episodes`, frame) of sample `index`."""
        if not 0 <= index < len(self):
            raise IndexError(f"sample {index} out of range for {len(self)} samples")
        pos = int(np.searchsorted(self._ends, index, side="right"))
        return pos, int(index - self._starts[pos])

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        bad = self.__dict__.get("_bad_positions")
        if bad and self.locate(int(index))[0] in bad:
            return self._instead_of_bad(int(index), None)
        try:
            return self.sample(index)
        except DatasetError as err:
            if not self.source.skip_bad:
                raise
            return self._instead_of_bad(int(index), err)

    def _instead_of_bad(self, index: int, err: DatasetError | None) -> dict[str, torch.Tensor]:
        """With skip_bad, a sample whose files fail to read (a corrupt image, found only when decoded) is
        replaced by the first frame of the next good episode, and its episode is reported (once per
        process, on stderr and in `skipped`) and never sampled again in this process."""
        bad = self.__dict__.setdefault("_bad_positions", set())
        pos = self.locate(index)[0]
        while True:
            if pos not in bad and err is not None:
                bad.add(pos)
                name = self.source.episode_names[self.episodes[pos]]
                self.skipped.append(SkippedEpisode(name, str(err)))
                print(f"warning: skipping episode {name}: {err}", file=sys.stderr)
            good = [
                p for p in range(pos + 1, pos + 1 + len(self.episodes)) if p % len(self.episodes) not in bad
            ]
            if not good:
                raise DatasetError(f"every episode failed to read ({len(bad)} skipped); last: {err}") from err
            pos = good[0] % len(self.episodes)
            try:
                return self.sample(int(self._starts[pos]))
            except DatasetError as again:
                err = again

    def sample(self, index: int, images: bool = True) -> dict[str, torch.Tensor]:
        """Sample `index`; without `images` no image is read or decoded (for cached image tokens)."""
        pos, frame = self.locate(int(index))
        ep = self.episodes[pos]
        src = self.source
        frames = [max(frame - i, 0) for i in reversed(range(self.obs_horizon))]  # To frames, oldest first
        sample: dict[str, torch.Tensor] = {}
        if images:
            views = torch.stack([self._views(ep, f) for f in frames], dim=1)  # [V,To,3,H,W] uint8
            if self.augment:
                gen = torch.Generator().manual_seed(self._sample_seed(int(index)))
                views = augment_views(views.flatten(0, 1), gen).unflatten(0, views.shape[:2])
            if self.obs_horizon == 1:
                views = views[:, 0]  # [V,3,H,W]
            sample.update({image_key(c): views[v].contiguous() for v, c in enumerate(src.cameras)})
        action = self._action[pos]
        n = len(action)
        steps = np.arange(frame, frame + self.chunk_size)
        is_pad = steps >= n
        sample[OBS_STATE] = self._stack([torch.from_numpy(self._state[pos][f].copy()) for f in frames])
        per_frame = [self._taxels(pos, ep, f) for f in frames]
        sample.update({k: self._stack([t[k] for t in per_frame]) for k in per_frame[0]})
        if src.tactile_images:  # tactile as images: uint8 [3,h,w], fit to tactile_image_size if given
            tac_images = [src.read_tactile_images(ep, f) for f in frames]
            for s in src.tactile_images:
                sample[tactile_key(s)] = self._stack([self._tactile_image(t[s]) for t in tac_images])
        sample[TASK_INDEX] = torch.tensor(int(self._task[pos][frame]), dtype=torch.int64)
        sample[ACTION] = torch.from_numpy(action[np.minimum(steps, n - 1)])
        sample[ACTION_IS_PAD] = torch.from_numpy(is_pad)
        sample["episode_index"] = torch.tensor(ep, dtype=torch.int64)
        sample["frame_index"] = torch.tensor(frame, dtype=torch.int64)
        return sample

    def _stack(self, per_frame: list[torch.Tensor]) -> torch.Tensor:
        return per_frame[0] if self.obs_horizon == 1 else torch.stack(per_frame)  # [(To,) ...]

    def _tactile_image(self, im: np.ndarray) -> torch.Tensor:
        if self.tactile_image_size is not None:
            return prepare_chw(im, self.tactile_image_size, self.resize)  # [3,h,w]
        return torch.from_numpy(np.require(im, requirements=("C", "W"))).permute(2, 0, 1)  # [3,h,w]

    def _views(self, ep: int, frame: int) -> torch.Tensor:
        views = self.source.read_images(ep, frame, fit=self.image_size, fit_mode=self.resize)
        return torch.stack(
            [
                torch.from_numpy(
                    np.require(prepare_image(views[c], self.image_size, self.resize), requirements="W")
                ).permute(2, 0, 1)
                for c in self.source.cameras
            ]
        )  # [V,3,H,W] uint8

    def _taxels(self, pos: int, ep: int, frame: int) -> dict[str, torch.Tensor]:
        if self.tactile_in_memory:
            return {
                tactile_key(s): torch.from_numpy(t[frame].astype(np.float32))
                for s, t in self._tactile[pos].items()
            }
        return {
            tactile_key(s): torch.from_numpy(np.array(t, dtype=np.float32))
            for s, t in self.source.read_tactile(ep, frame).items()
        }

    def _sample_seed(self, index: int) -> int:
        return int(
            np.random.SeedSequence([self.seed, self.epoch, index]).generate_state(1, dtype=np.uint64)[0] >> 1
        )

    def sample_weights(self, task_weights: Mapping[int, float]) -> torch.Tensor:
        """Per-sample weights for `WeightedRandomSampler` under which task t is drawn with probability
        proportional to task_weights[t] (frames within a task equally likely)."""
        tasks = np.concatenate(self._task)
        present = sorted(set(tasks.tolist()))
        missing = [t for t in present if t not in task_weights]
        if missing:
            raise ValueError(f"task_weights has no weight for tasks {missing}; tasks present: {present}")
        if any(task_weights[t] < 0 for t in present):
            raise ValueError(f"task weights must be >= 0, got {dict(task_weights)}")
        counts = {t: int((tasks == t).sum()) for t in present}
        w = np.array([task_weights[t] / counts[t] for t in tasks.tolist()], dtype=np.float64)
        if not w.sum() > 0:
            raise ValueError("all task weights are zero")
        return torch.from_numpy(w)

    def describe(self) -> dict[str, Any]:
        return {
            "episodes": len(self.episodes),
            "samples": len(self),
            "chunk_size": self.chunk_size,
            "image_size": list(self.image_size),
            "tactile_in_memory": self.tactile_in_memory,
            "skipped": [str(s) for s in self.skipped],
        }


def _compact(t: np.ndarray) -> np.ndarray:
    """uint16 when the taxels are integers in 0..65535 (raw sensor counts), float32 otherwise."""
    if t.size and t.min() >= 0 and t.max() <= 65535 and np.array_equal(t, np.round(t)):
        return t.astype(np.uint16)
    return t.astype(np.float32)

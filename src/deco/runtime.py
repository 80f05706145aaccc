"""PolicyRuntime: a checkpoint turned into actions, one raw robot observation at a time.

A raw observation is a dict of numpy values keyed as in deco.constants:

    observation.images.<cam>     uint8 [H, W, 3] at the camera's own size (fitted here as in training)
    observation.state            float [S]
    observation.tactile.<s>      float/int [K] raw taxels (or uint8 [h, w, 3] for image tactile)
    task_index                   int

It is checked against the checkpoint's features (names, shapes, dtypes, values finite as float32 and not
far outside the training range), prepared exactly as training prepared it (deco.data.transforms fits the
images; the network normalises), and sampled into a de-normalised chunk [T, A]; a chunk that is not finite
raises NonFiniteActionError instead of reaching a robot. `select_action` adds the action queue a 30 Hz
control loop wants:

    replanning   a new chunk every `n_action_steps` executed actions
    stride       execute every `action_stride`-th action of a chunk (chunk[::stride])
    ensembling   ACT-style: a new chunk every step; each step's action is the weighted mean of every
                 chunk that covers it, weight exp(-coeff * i), i = 0 for the oldest chunk

The network needs only `cfg` (chunk_size, action_dim and the input fields), `normalizer.stats`,
`cameras`, `tactile_sensors`, `checkpoint_config` and `predict_action_chunk(batch, noise=[B, T, A])`;
`predict_batch` samples several prepared observations in one forward (the server batches clients so), and
`select_actions` steps several sessions of one network at once (batched closed-loop evaluation).
"""

from __future__ import annotations

import copy
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from deco.baselines.policies import load_policy
from deco.constants import FPS, OBS_STATE, OBS_TACTILE, TASK_INDEX
from deco.data.transforms import check_resize_mode, prepare_chw
from deco.observation import Feature, ObservationError, observation_features
from deco.policy import DecoPolicy

RANGE_TOLERANCE = 100.0  # a state value more than this many dataset spans outside the range is refused
MIN_SPAN = 0.05  # the least span a state dimension counts as having, however little it moved in the data


def episode_noise_seed(seed: int, episode_seed: int) -> int:
    """The sampler's seed for one episode of a runtime seeded with `seed`: a function of both, so that the
    episodes of an evaluation draw independent noise (restarting one seed every episode gives every episode
    the same draws, and a policy whose choice rests on its noise makes one choice for all of them)."""
    state = np.random.SeedSequence([seed % 2**64, episode_seed % 2**64]).generate_state(1, np.uint64)
    return int(state[0] >> np.uint64(1))


class NonFiniteActionError(RuntimeError):
    """The network produced NaN or inf actions: they must never reach a robot."""


class TemporalEnsembler:
    """ACT's temporal ensemble, computed online: O(L) memory instead of every past chunk.

    Each slot keeps the running weighted mean of the predictions that cover it and their count c; a new
    prediction for that slot is the (c+1)-th, with weight exp(-coeff * c) (the oldest has weight 1). ACT's
    positive coeff trusts the oldest plans most; a negative one trusts the newest most, which averages
    recent plans (about 1 / (1 - exp(coeff)) of them) and still follows what the latest observation says.
    """

    def __init__(self, coeff: float, horizon: int) -> None:
        self.coeff = float(coeff)
        self.weights = np.exp(-self.coeff * np.arange(horizon))  # [L]
        self.cum_weights = np.cumsum(self.weights)  # [L]
        self.reset()

    def reset(self) -> None:
        self._mean: np.ndarray | None = None  # [L-1, A] float64, slot 0 = the next step
        self._count: np.ndarray | None = None  # [L-1] int

    def update(self, plan: np.ndarray) -> np.ndarray:
        """Fold in the plan [L, A] made at this step; return this step's action [A]."""
        plan = plan.astype(np.float64)
        if self._mean is None:
            mean, count = plan, np.ones(len(plan), dtype=np.int64)
        else:
            n, c = len(self._mean), self._count
            old = (self._mean * self.cum_weights[c - 1, None] + plan[:n] * self.weights[c, None]) / (
                self.cum_weights[c, None]
            )
            mean = np.concatenate([old, plan[n:]])
            count = np.concatenate([c + 1, np.ones(len(plan) - n, dtype=np.int64)])
        self._mean, self._count = mean[1:], count[1:]
        return mean[0].astype(np.float32)


def state_bounds(
    stats: Mapping[str, Any], dim: int, tolerance: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """(low, high) beyond which a state value is far outside the dataset: `tolerance` spans of the
    dataset's [min, max] (or mean +- 3 std) on either side; a constant dimension spans its magnitude."""
    st = stats.get(OBS_STATE)
    if not dim or not isinstance(st, Mapping):
        return None
    if "min" in st and "max" in st:
        found = _state_stat_pair(st, "min", "max", dim)
    elif "mean" in st and "std" in st:
        found = _state_stat_pair(st, "mean", "std", dim)
        if found is not None:
            found = (found[0] - 3 * found[1], found[0] + 3 * found[1])
    else:
        return None
    if found is None:
        return None
    lo, hi = found
    # At least MIN_SPAN per dimension: a joint that never moved in the demonstrations (a head at 0 rad, the
    # fingers of a hand kept flat) still admits what contact does to it (+-5 rad at the default tolerance;
    # contact bent DECO-Sim's flat fingers 1.2-1.3 rad in probe_button); 1e7 and 1e12 are still refused.
    span = np.maximum.reduce([hi - lo, np.abs(lo), np.abs(hi), np.full(dim, MIN_SPAN)])
    return lo - tolerance * span, hi + tolerance * span


def state_range(stats: Mapping[str, Any], dim: int) -> tuple[np.ndarray, np.ndarray]:
    """The dataset's per-dimension state [min, max] (float32), from a checkpoint's normalisation stats."""
    st = stats.get(OBS_STATE)
    found = _state_stat_pair(st, "min", "max", dim) if isinstance(st, Mapping) else None
    if found is None:
        raise ValueError(
            f"clamp_state needs the state's min and max ({dim} numbers each) in the checkpoint's "
            "normalization.json"
        )
    return found[0].astype(np.float32), found[1].astype(np.float32)


def _state_stat_pair(st: Mapping[str, Any], a: str, b: str, dim: int) -> tuple[np.ndarray, np.ndarray] | None:
    """st[a] and st[b] as float64 vectors of length `dim`, or None when either is missing or malformed."""
    try:
        x, y = np.asarray(st[a], np.float64), np.asarray(st[b], np.float64)
    except (KeyError, TypeError, ValueError):
        return None
    return (x, y) if x.shape == y.shape == (dim,) else None


class PolicyRuntime:
    """A DecoPolicy network plus raw-observation checks, image fitting, seeding and the action queue.

    Several runtimes may share one network (`session()`): each keeps its own queue and random stream,
    which is how the server gives every client its own action state.
    """

    def __init__(
        self,
        net: DecoPolicy,
        *,
        n_action_steps: int | None = None,
        action_stride: int = 1,
        temporal_ensemble_coeff: float | None = None,
        seed: int | None = None,
        resize: str | None = None,
        adapter_sha256: str | None = None,
        range_tolerance: float | None = RANGE_TOLERANCE,
        clamp_state: bool = False,
        noise_scale: float = 1.0,
        hide_touch: bool = False,
    ) -> None:
        cfg = net.cfg
        if cfg.prompt_dim:
            raise ValueError(
                f"this checkpoint attends to language prompts (prompt_dim={cfg.prompt_dim}); the runtime has "
                "no prompt encoder yet, so it cannot serve it"
            )
        ckpt = net.checkpoint_config
        resize = (
            resize or ckpt.get("data", {}).get("resize") or ckpt.get("train", {}).get("resize") or "letterbox"
        )
        check_resize_mode(resize)
        if not (np.isfinite(noise_scale) and noise_scale >= 0):
            raise ValueError(f"noise_scale must be a finite number >= 0, got {noise_scale}")
        if action_stride < 1:
            raise ValueError(f"action_stride must be >= 1, got {action_stride}")
        plan_len = len(range(0, cfg.chunk_size, action_stride))  # actions of one chunk at this stride
        if temporal_ensemble_coeff is None and n_action_steps is None:
            temporal_ensemble_coeff = getattr(
                net, "temporal_ensemble_coeff", None
            )  # the policy's default (ACT)
        if temporal_ensemble_coeff is not None:
            if n_action_steps not in (None, 1):
                raise ValueError(
                    f"temporal ensembling replans every step: n_action_steps must be 1, got {n_action_steps}"
                )
            n_action_steps = 1
        elif n_action_steps is None:
            n_action_steps = max(1, plan_len // 2)  # 16 of 32 for DECO-50
        if not 1 <= n_action_steps <= plan_len:
            raise ValueError(
                f"n_action_steps must be in [1, {plan_len}] (chunk {cfg.chunk_size} at stride {action_stride}), "
                f"got {n_action_steps}"
            )
        self.net = net
        self.resize = resize
        self.n_action_steps = n_action_steps
        self.action_stride = action_stride
        self.temporal_ensemble_coeff = temporal_ensemble_coeff
        self.seed = seed
        self.noise_scale = float(noise_scale)
        self.adapter_sha256 = adapter_sha256
        self.features = observation_features(net)
        # Every tactile reading replaced by zeros before the network sees it (after the checks): the control
        # that tells whether a tactile policy's behaviour needs what the pads read at run time.
        self._hidden = tuple(k for k in self.features if k.startswith(OBS_TACTILE)) if hide_touch else ()
        if hide_touch and not self._hidden:
            raise ValueError("hide_touch: this policy reads no tactile sensor, so there is no touch to hide")
        self.range_tolerance = range_tolerance
        self._bounds = (
            state_bounds(net.normalizer.stats, cfg.state_dim, range_tolerance)
            if range_tolerance is not None
            else None
        )
        # The state clamped to the dataset's per-dimension [min, max] before it reaches the network: a
        # joint beyond anything demonstrated (a thumb closed on a missed grasp, a head that never moved in
        # the demonstrations drifting by 1e-7 rad) otherwise reaches the network tens of stds out.
        self._state_range = state_range(net.normalizer.stats, cfg.state_dim) if clamp_state else None
        self._generator = torch.Generator().manual_seed(seed) if seed is not None else None
        self._queue: deque[np.ndarray] = deque()
        self.obs_horizon = cfg.obs_horizon  # frames the network sees: the runtime keeps the last ones
        self._history: deque[dict[str, torch.Tensor]] = deque(maxlen=self.obs_horizon)
        self._ensembler = (
            TemporalEnsembler(temporal_ensemble_coeff, plan_len)
            if temporal_ensemble_coeff is not None
            else None
        )

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path,
        adapter: str | Path | None = None,
        *,
        device: str | torch.device = "cpu",
        n_action_steps: int | None = None,
        action_stride: int = 1,
        temporal_ensemble_coeff: float | None = None,
        seed: int | None = None,
        range_tolerance: float | None = RANGE_TOLERANCE,
        backend: str = "torch",
        num_steps: int | None = None,
        clamp_state: bool = False,
        noise_scale: float = 1.0,
        hide_touch: bool = False,
    ) -> PolicyRuntime:
        """Load a checkpoint directory (and optionally a plug-in adapter directory on top).

        n_action_steps=None replans after half the (strided) chunk: 16 of 32 for DECO-50. backends
        "onnxruntime", "openvino" and "openvino-bf16" run a DECO checkpoint exported to ONNX (exported into a
        cache at the first load), or an exported folder (`deco export`), on the CPU; "torch-compile" compiles
        a DECO checkpoint's sampler with torch.compile at load, on `device`; see deco.backends.
        num_steps overrides the checkpoint's sampler steps (DECO's Euler, DP's DDIM) on the torch backends.
        clamp_state clamps each observed state to the dataset's per-dimension [min, max] before the network
        sees it (after the range check). noise_scale multiplies the sampler's starting noise (see
        draw_noise). hide_touch gives the network every tactile reading as zeros (a tactile policy only)."""
        from deco.backends import EXPORTED_BACKENDS, check_backend
        from deco.backends.runners import exported_policy
        from deco.checkpoint import read_json

        if check_backend(backend) in EXPORTED_BACKENDS:
            if num_steps is not None:
                raise ValueError("an ONNX export fixes its sampler steps: num_steps needs the torch backend")
            if torch.device(device).type != "cpu":
                raise ValueError(f"the {backend} backend runs on the CPU, got device {str(device)!r}")
            runner, options = exported_policy(backend)
            net = runner.from_checkpoint(path, adapter=adapter, **options)
        else:
            from deco.backends.onnx_export import SPEC_FILE

            if (Path(path) / SPEC_FILE).is_file():
                raise ValueError(
                    f"{path} is an ONNX export (`deco export`): run it with backend 'onnxruntime' or "
                    "'openvino'"
                )
            net = load_policy(path, adapter=adapter, device=device, num_steps=num_steps)  # DECO, DP or ACT
            if backend == "torch-compile":
                from deco.backends.compiled import compile_sampler

                compile_sampler(net)  # compiled now, on a zero observation: not at the first chunk
        adapter_sha = (
            read_json(Path(adapter) / "adapter_config.json").get("adapter_sha256")
            if adapter
            else getattr(net, "adapter_sha256", None)  # an ONNX export records its built-in adapter's
        )
        return cls(
            net,
            n_action_steps=n_action_steps,
            action_stride=action_stride,
            temporal_ensemble_coeff=temporal_ensemble_coeff,
            seed=seed,
            adapter_sha256=adapter_sha,
            range_tolerance=range_tolerance,
            clamp_state=clamp_state,
            noise_scale=noise_scale,
            hide_touch=hide_touch,
        )

    @property
    def clamp_state(self) -> bool:
        """Whether observed states are clamped to the dataset's range before the network sees them."""
        return self._state_range is not None

    @property
    def hide_touch(self) -> bool:
        """Whether the network is given every tactile reading as zeros."""
        return bool(self._hidden)

    def session(self) -> PolicyRuntime:
        """A runtime sharing this one's network and settings, with a fresh queue and its own random stream
        (seeded like this one was)."""
        other = copy.copy(self)
        other._generator = torch.Generator().manual_seed(self.seed) if self.seed is not None else None
        other._queue = deque()
        other._history = deque(maxlen=self.obs_horizon)
        other._ensembler = copy.deepcopy(self._ensembler)
        other.reset()
        return other

    # ---- observations -------------------------------------------------------------------------------
    def check_observation(self, obs: Mapping[str, Any]) -> None:
        """Raise ObservationError listing every key that is missing, unexpected or malformed."""
        if not isinstance(obs, Mapping):
            raise ObservationError([f"expected a dict of features, got {type(obs).__name__}"])
        problems = [
            f"missing key {key!r} ({_describe(f)})" for key, f in self.features.items() if key not in obs
        ]
        problems += [
            f"unexpected key {key!r}; this policy takes {sorted(self.features)}"
            for key in obs
            if key not in self.features
        ]
        problems += [
            p for key, f in self.features.items() if key in obs and (p := f.check(obs[key])) is not None
        ]
        if not problems and self._bounds is not None and OBS_STATE in obs:
            state = np.asarray(obs[OBS_STATE], np.float64)
            problems += _out_of_range(state, *self._bounds, self.range_tolerance)
        if problems:
            raise ObservationError(problems)

    def to_batch(self, obs: Mapping[str, Any]) -> dict[str, torch.Tensor]:
        """A checked raw observation -> a batch of one, as training batches are (images fitted, uint8 CHW)."""
        self.check_observation(obs)
        batch: dict[str, torch.Tensor] = {}
        for key, f in self.features.items():
            value = obs[key]
            if f.kind == "image":
                img = prepare_chw(np.asarray(value), f.fitted_to, self.resize)  # type: ignore[arg-type]
                batch[key] = img[None]  # [1, 3, H, W] uint8
            elif f.kind == "vector":
                vec = np.array(value, dtype=np.float32)
                if key == OBS_STATE and self._state_range is not None:
                    vec = np.clip(vec, *self._state_range)
                elif key in self._hidden:
                    vec = np.zeros_like(vec)
                batch[key] = torch.from_numpy(vec)[None]  # [1, n]
            else:
                batch[key] = torch.tensor([int(np.asarray(value).reshape(()))], dtype=torch.int64)  # [1]
        return batch

    def observe(self, obs: Mapping[str, Any], prepare: bool = True) -> dict[str, torch.Tensor] | None:
        """One executed step's observation: checked, and the batch to sample from when `prepare`.

        For a network that sees the last To > 1 frames (Diffusion Policy), every observation is also
        appended to this session's history, and the batch is the history stacked on dim 1 as training
        stacked it ([1, To, ...]; an episode's first frame repeats until there are To; the task index stays
        [1]). Call it for every step of an episode (select_action does), after `reset`."""
        if self.obs_horizon == 1:
            if prepare:
                return self.to_batch(obs)
            self.check_observation(obs)
            return None
        batch = self.to_batch(obs)
        self._history.append(batch)
        if not prepare:
            return None
        frames = [self._history[0]] * (self.obs_horizon - len(self._history)) + list(self._history)
        return {
            k: v if k == TASK_INDEX else torch.stack([f[k] for f in frames], dim=1) for k, v in batch.items()
        }

    # ---- actions ------------------------------------------------------------------------------------
    def predict_action_chunk(
        self,
        obs: Mapping[str, Any],
        *,
        generator: torch.Generator | None = None,
        noise: torch.Tensor | None = None,
    ) -> np.ndarray:
        """De-normalised action chunk (T, A) float32 for one raw observation. The starting noise is
        `noise` (T, A) when given, else drawn from `generator`, else from this policy's seeded stream,
        else from torch's global RNG. NonFiniteActionError when the chunk has NaN or inf."""
        batch = self.observe(obs)
        if noise is None:
            noise = self.draw_noise(generator)
        return check_actions(self.predict_batch([batch], noise[None])[0])

    def draw_noise(self, generator: torch.Generator | None = None) -> torch.Tensor:
        """The starting noise (T, A) of this runtime's next chunk: from `generator`, else its seeded
        stream, else torch's global RNG (drawn as the network itself would draw it), times `noise_scale`.

        noise_scale < 1 samples nearer the centre of the prior (a lower temperature; 0 starts every chunk
        from zero, so the chunk is a deterministic function of the observation); 1, the default, is the
        distribution the network was trained to transport. The stream advances the same at every scale."""
        cfg = self.net.cfg
        g = generator if generator is not None else self._generator
        noise = torch.randn((cfg.chunk_size, cfg.action_dim), generator=g, dtype=torch.float32)
        return noise if self.noise_scale == 1.0 else noise * self.noise_scale

    def predict_batch(self, batches: list[dict[str, torch.Tensor]], noise: torch.Tensor) -> np.ndarray:
        """De-normalised chunks [B, T, A] float32 of B prepared observations (`to_batch`) and their
        starting noise [B, T, A], in one forward. Not checked for finiteness (see check_actions)."""
        batch = (
            batches[0] if len(batches) == 1 else {k: torch.cat([b[k] for b in batches]) for k in batches[0]}
        )
        with torch.inference_mode():
            chunk = self.net.predict_action_chunk(batch, noise=noise)  # [B, T, A]
        return chunk.float().cpu().numpy()

    def plan(self, chunk: np.ndarray) -> np.ndarray:
        """The actions of a chunk that are executed, in order: chunk[::action_stride]."""
        return chunk[:: self.action_stride]

    def select_action(self, obs: Mapping[str, Any]) -> np.ndarray:
        """The action (A,) to execute now. Samples a chunk when the queue is empty (or every step when
        temporal ensembling is on); otherwise the observation is not used (nor checked)."""
        return select_actions([self], [obs])[0]

    def needs_chunk(self) -> bool:
        """Whether the next `select_action` samples a chunk (queue empty, or ensembling)."""
        return self._ensembler is not None or not self._queue

    def take_action(self, chunk: np.ndarray | None) -> np.ndarray:
        """One step of the queue: `chunk` (T, A) is the freshly sampled chunk when `needs_chunk()`."""
        if self.needs_chunk():
            if chunk is None:
                raise ValueError("the action queue is empty: pass the chunk sampled for this step")
            if self._ensembler is not None:
                return self._ensembler.update(self.plan(chunk))
            self._queue.extend(self.plan(chunk)[: self.n_action_steps])
        return self._queue.popleft()

    def reset(self, episode_seed: int | None = None) -> None:
        """Start a new episode: empty the queue and ensemble, and rewind the seeded random stream so that a
        seeded episode is reproducible. Without `episode_seed` every episode restarts the same stream; with
        it the stream is the episode's own (`episode_noise_seed`), so that episodes draw independent noise
        and every policy run on that episode the same."""
        self._queue.clear()
        self._history.clear()
        if self._ensembler is not None:
            self._ensembler.reset()
        if self._generator is not None:
            seed = self.seed if episode_seed is None else episode_noise_seed(self.seed, episode_seed)
            self._generator.manual_seed(seed)

    # ---- description --------------------------------------------------------------------------------
    @property
    def metadata(self) -> dict[str, Any]:
        """What a client needs to talk to this policy; plain values only (msgpack/JSON-able)."""
        cfg, ckpt = self.net.cfg, self.net.checkpoint_config
        data = ckpt.get("data", {})
        return {
            "policy": cfg.policy,
            "obs_horizon": self.obs_horizon,
            "preset": ckpt.get("preset"),
            "checkpoint_sha256": ckpt.get("weights_sha256"),
            "adapter_sha256": self.adapter_sha256,
            "features": {key: f.describe() for key, f in self.features.items()},
            "action_shape": [cfg.chunk_size, cfg.action_dim],
            "action_dtype": "float32",
            "chunk_size": cfg.chunk_size,
            "action_dim": cfg.action_dim,
            "fps": data.get("fps", FPS),
            "cameras": list(self.net.cameras),
            "tactile_sensors": list(self.net.tactile_sensors),
            "tactile": cfg.tactile,
            "image_size": list(cfg.image_size),
            "resize": self.resize,
            "num_tasks": cfg.num_tasks,
            "num_steps": self.net.num_steps,
            "n_action_steps": self.n_action_steps,
            "action_stride": self.action_stride,
            "temporal_ensemble_coeff": self.temporal_ensemble_coeff,
            "clamp_state": self.clamp_state,
            "noise_scale": self.noise_scale,
            "hide_touch": self.hide_touch,
        }


def select_actions(
    sessions: Sequence[PolicyRuntime], observations: Sequence[Mapping[str, Any]]
) -> list[np.ndarray]:
    """Each session's `select_action` for its observation, with the chunks that are due sampled in one
    forward. The sessions share one network (`PolicyRuntime.session()`) and each keeps its own queue,
    history and noise stream, so every action is the one that session's own `select_action` gives, to float
    rounding (a batch sums in another order). Raises on the first bad observation or non-finite chunk; the
    sessions' state is then undefined (reset them)."""
    if len(sessions) != len(observations):
        raise ValueError(f"{len(sessions)} sessions and {len(observations)} observations")
    if not sessions:
        return []
    net = sessions[0].net
    if any(s.net is not net for s in sessions):
        raise ValueError("sessions of different networks cannot share a forward: make them with session()")
    batches: dict[int, dict[str, torch.Tensor]] = {}  # of the sessions whose chunk is due
    for i, (s, obs) in enumerate(zip(sessions, observations)):
        if s.needs_chunk():
            batches[i] = s.observe(obs)  # type: ignore[assignment]
        elif s.obs_horizon > 1:
            s.observe(obs, prepare=False)  # the observation history sees every executed step
    chunks: dict[int, np.ndarray] = {}
    if batches:
        noise = torch.stack([sessions[i].draw_noise() for i in batches])
        sampled = sessions[0].predict_batch(list(batches.values()), noise)  # one network: any session
        chunks = {i: check_actions(chunk) for i, chunk in zip(batches, sampled)}
    return [s.take_action(chunks.get(i)) for i, s in enumerate(sessions)]


def check_actions(chunk: np.ndarray) -> np.ndarray:
    """`chunk` itself when every value is finite, else NonFiniteActionError."""
    finite = np.isfinite(chunk)
    if not finite.all():
        raise NonFiniteActionError(
            f"the policy produced {int((~finite).sum())} NaN/inf action values of {chunk.size}; refusing to "
            "send them (check the observation against the training data, and the checkpoint's weights)"
        )
    return chunk


def _out_of_range(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, tolerance: float | None) -> list[str]:
    bad = np.flatnonzero((x < lo) | (x > hi))
    if not len(bad):
        return []
    return [
        f"{OBS_STATE}: values far outside the training range at indices {bad[:8].tolist()}: got "
        f"{x[bad[:4]].tolist()}, accepted [{lo[bad[0]]:.4g}, {hi[bad[0]]:.4g}] at index {bad[0]} "
        f"({tolerance:g} dataset spans beyond its range; check units and joint order)"
    ]


def _describe(f: Feature) -> str:
    d = f.describe()
    return f"{d['dtype']} {d['shape']}"

"""Which LeRobot features are cameras, tactile sensors, or other streams, by name or by explicit mapping.

LeRobot datasets name cameras `observation.images.<cam>` or, with one camera, `observation.image`;
tactile datasets store tactile as `observation.tactile.<sensor>` vectors (ours), as images
(`observation.images.tactile_<sensor>`), or inside the state (`observation.state.tactile_<sensor>`). The
defaults recognise all of these; `camera_keys` / `tactile_keys` ({feature key: name}) replace them. Other
numeric features (`next.reward`, `next.done`, extra state streams) are carried through a conversion as
extras; what cannot be used is listed with the reason, never dropped silently.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from deco.constants import ACTION, OBS_IMAGES, OBS_STATE, OBS_TACTILE, TASK_INDEX
from deco.data.errors import DatasetError

BOOKKEEPING = ("timestamp", "frame_index", "episode_index", "index", TASK_INDEX)
_VISUAL = ("video", "image")
_NUMERIC = re.compile(r"^(float(16|32|64)|u?int(8|16|32|64)|bool)$")


@dataclass
class FeatureMap:
    cameras: dict[str, str] = field(default_factory=dict)  # camera name -> feature key
    tactile: dict[str, str] = field(default_factory=dict)  # sensor name -> numeric vector feature key
    tactile_images: dict[str, str] = field(default_factory=dict)  # sensor name -> image feature key
    extras: dict[str, dict[str, Any]] = field(default_factory=dict)  # numeric feature key -> its spec
    unused: dict[str, str] = field(default_factory=dict)  # feature key -> why it is not read


def parse_key_map(spec: str | Sequence[str] | Mapping[str, str] | None) -> dict[str, str] | None:
    """`"observation.image=front,observation.images.wrist"` (or a list, or a dict) -> {key: name}; a key
    without `=name` is named by its last dotted part."""
    if spec is None:
        return None
    if isinstance(spec, Mapping):
        return {str(k): str(v) for k, v in spec.items()}
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    out = {}
    for item in (i.strip() for i in items):
        if not item:
            continue
        key, _, name = item.partition("=")
        out[key.strip()] = name.strip() or key.strip().rsplit(".", 1)[-1]
    return out


def _sensor_name(rest: str) -> str:
    """`tactile_left` -> `left`, `.tactile` -> `tactile`, `s.tactile_depth` -> `depth`."""
    last = rest.strip("._").rsplit(".", 1)[-1]
    return re.sub(r"^tactile[._]*", "", last) or "tactile"


def map_features(
    features: Mapping[str, Mapping[str, Any]],
    *,
    camera_keys: Mapping[str, str] | None = None,
    tactile_keys: Mapping[str, str] | None = None,
    where: str = "meta/info.json",
) -> FeatureMap:
    fm = FeatureMap()
    taken = {OBS_STATE, ACTION, *BOOKKEEPING}
    for kind, given in (("camera", camera_keys), ("tactile", tactile_keys)):
        unknown = sorted(set(given or {}) - set(features))
        if unknown:
            raise DatasetError(
                f"--{kind}-keys names features {unknown} that the dataset does not have; "
                f"features: {sorted(features)}",
                path=where,
            )
    if camera_keys is not None:
        for key, name in camera_keys.items():
            if features[key].get("dtype") not in _VISUAL:
                raise DatasetError(
                    f"camera key {key!r} is a {features[key].get('dtype')} feature, not video or image",
                    path=where,
                )
            fm.cameras[name] = key
            taken.add(key)
    if tactile_keys is not None:
        for key, name in tactile_keys.items():
            dtype = str(features[key].get("dtype"))
            if dtype in _VISUAL:
                fm.tactile_images[name] = key
            elif _NUMERIC.match(dtype):
                fm.tactile[name] = key
            else:
                raise DatasetError(
                    f"tactile key {key!r} has dtype {dtype}, not numbers or images", path=where
                )
            taken.add(key)
    img_prefix, tac_prefix = OBS_IMAGES + ".", OBS_TACTILE + "."
    for key, ft in features.items():
        if key in taken:
            continue
        dtype = str(ft.get("dtype"))
        if dtype in _VISUAL:
            sub = key[len(img_prefix) :] if key.startswith(img_prefix) else None
            if tactile_keys is None and sub is not None and sub.startswith("tactile"):
                fm.tactile_images[_sensor_name(sub)] = key
            elif camera_keys is None and (sub is not None or key == "observation.image"):
                fm.cameras[sub or "image"] = key
            else:
                why = "--camera-keys / --tactile-keys do not name it" if camera_keys or tactile_keys else ""
                fm.unused[key] = f"a {dtype} feature that is neither a camera nor tactile {why}".strip()
            continue
        if not _NUMERIC.match(dtype):
            fm.unused[key] = f"dtype {dtype} is not numeric"
            continue
        if tactile_keys is None and key.startswith(tac_prefix):
            fm.tactile[key[len(tac_prefix) :]] = key
        elif tactile_keys is None and key.startswith(OBS_STATE) and "tactile" in key[len(OBS_STATE) :]:
            fm.tactile[_sensor_name(key[len(OBS_STATE) :])] = key
        else:
            fm.extras[key] = dict(ft)
    return fm

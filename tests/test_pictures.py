"""Pictures that explain themselves: rollout frames, the loss plot, `deco viz` labels."""

from __future__ import annotations

import numpy as np

from deco.constants import STATE_DIM
from deco.data.viz import _curve_groups, task_label
from deco.eval.video import HEADER_HEIGHT as HEADER
from deco.eval.video import compose_frame
from deco.train.logger import loss_figure

OBS = {
    "observation.images.left": np.full((60, 80, 3), 90, np.uint8),
    "observation.images.right": np.full((60, 80, 3), 90, np.uint8),
    "observation.tactile.left": np.zeros(1062, np.float32),
    "observation.tactile.right": np.zeros(1062, np.float32),
}
STAGES = ("lid_down", "latched", "released")


def _green(img: np.ndarray) -> int:
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return int(((g > 120) & (r < 80) & (b < 100)).sum())


def _info(reached, success=False, failure=None) -> dict:
    return {
        "step": 7,
        "stages": STAGES,
        "stages_reached": list(reached),
        "success": success,
        "failure": failure,
    }


def test_rollout_frame_header_shows_stages_and_outcome():
    none = compose_frame(OBS, _info([False, False, False]), title="lid_press")
    two = compose_frame(OBS, _info([True, False, True]))
    done = compose_frame(OBS, _info([True, True, True], success=True))
    failed = compose_frame(OBS, _info([False] * 3, failure="timeout"))
    assert none.shape == two.shape and none.shape[0] % 2 == 0 and none.shape[1] % 2 == 0
    # Reached stages turn green (whatever the earlier ones did), success adds a green word, failure red.
    assert _green(none[:HEADER]) == 0 < _green(two[:HEADER]) < _green(done[:HEADER])
    red = failed[:HEADER].astype(int)
    assert ((red[..., 0] > 150) & (red[..., 1] < 80)).sum() > 0
    # Below the header: captions, the views as rendered, the hands and the colour scale.
    assert none.shape[0] > HEADER + 60 + 30
    assert (none[HEADER:] == 90).all(-1).sum() >= 2 * 60 * 80  # both views untouched
    without_info = compose_frame(OBS)
    assert without_info.shape == none.shape and _green(without_info[:HEADER]) == 0


def test_touch_shows_in_the_frame():
    pressed = dict(OBS, **{"observation.tactile.right": np.full(1062, 300.0, np.float32)})
    a, b = compose_frame(OBS), compose_frame(pressed)
    diff = np.any(a != b, axis=-1)
    assert diff.sum() > 1000 and diff[:, : a.shape[1] // 2].sum() == 0  # only the right hand's tile changed


def test_loss_figure_has_title_label_and_legend_off_the_data():
    rows = [{"step": s, "train/loss": 2.0 / s} for s in range(1, 101)] + [{"step": 50, "val/loss": 0.05}]
    fig = loss_figure(rows, "Training loss: debug (vision stage)")
    (ax,) = fig.axes
    assert ax.get_title() == "Training loss: debug (vision stage)" and "loss" in ax.get_ylabel()
    fig.canvas.draw()
    legend = ax.get_legend().get_window_extent()
    assert legend.y1 <= ax.get_window_extent().y0  # under the axes, not on the curves
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("validation" in t for t in labels) and any("train" in t for t in labels)


def test_viz_names_the_task_and_groups_the_curves():
    class Source:
        task_names = ["pick_place", "lid_press"]

    assert task_label(Source(), 1) == "lid_press (task 1)" and task_label(Source(), 5) == "task 5"
    groups = _curve_groups(STATE_DIM)
    assert [g.split(" (")[0] for g, _ in groups] == [
        "left arm",
        "left hand",
        "right arm",
        "right hand",
        "head",
    ]
    covered = sorted(i for _, sl in groups for i in range(STATE_DIM)[sl])
    assert covered == list(range(STATE_DIM))
    assert _curve_groups(9) == [("state / action (9 dims)", slice(0, 9))]

"""Tasks and experts: the experts succeed on seeded episodes; success needs what the task says it needs;
on the strongly tactile tasks, touch carries what nothing else does, so a touch-blind expert fails."""

from __future__ import annotations

import numpy as np
import pytest

import deco.sim  # noqa: F401
from deco.constants import RIGHT_ARM_SLICE, RIGHT_HAND_SLICE, tactile_key
from deco.sim.env import DecoSimEnv
from deco.sim.experts import EXPERTS, make_expert
from deco.sim.experts.base import HAND_FLAT, PALM_DOWN, ScriptedExpert
from deco.sim.experts.blind import SWEEP_SEED, blind_candidates, run_blind, sweep_blind
from deco.sim.tasks import TASKS
from deco.sim.tasks.lid_press import BOX_X, BOX_Y, LATCH_FORCE, LID_TRAVEL, STOP_STIFFNESS
from deco.sim.tasks.pick_place import BLOCK_START_X, BLOCK_START_Y, PLATE_START_X, PLATE_START_Y
from deco.sim.tasks.plug_insert import (
    BREAK_FORCE,
    FRICTION,
    IMPACT_FORCE,
    SEAT_DEPTH,
    SEAT_LEVEL,
    SEAT_STIFFNESS,
    SLAM_SPEED,
    SOCKET_X,
    SOCKET_Y,
)
from deco.sim.tasks.probe_button import BUTTONS_X, BUTTONS_Y, CLASSES, SAMPLE_X, SAMPLE_Y


def _rollout(env, policy, seed):
    obs, info = env.reset(seed=seed)
    policy.reset()
    while True:
        obs, _, terminated, truncated, info = env.step(policy.select_action(obs))
        if terminated or truncated:
            return info


@pytest.mark.parametrize("task", sorted(TASKS))
def test_expert_succeeds_on_seeded_episodes(task):
    env = DecoSimEnv(task, render=False)
    expert = make_expert(env)
    infos = [_rollout(env, expert, seed) for seed in (11, 12, 13)]
    assert all(i["success"] for i in infos), infos
    assert all(i["stage"] == len(env.stages) and all(i["stages_reached"]) for i in infos)


def test_every_task_has_an_expert_and_a_touch_class():
    assert set(EXPERTS) == set(TASKS)
    assert {name: cls.touch for name, cls in TASKS.items()} == {
        "pick_place": "weak",
        "lid_press": "strong",
        "plug_insert": "strong",
        "probe_button": "strong",
    }


def test_pick_place_randomises_the_scene():
    env = DecoSimEnv("pick_place", render=False)
    starts = []
    for seed in range(3):
        env.reset(seed=seed)
        starts.append(np.concatenate([env.data.xpos[env.task.block], env.data.xpos[env.task.plate]]))
    assert np.ptp(np.stack(starts), axis=0)[[0, 1, 3, 4]].min() > 1e-3


DRAWN = {
    "pick_place": {"plate_x", "plate_y", "block_x", "block_y", "block_yaw"},
    "lid_press": {"box_x", "box_y", "stop_stiffness"},
    "plug_insert": {"socket_x", "socket_y", "seat_depth", "friction"},
    "probe_button": {"sample_x", "sample_y", "buttons_x", "buttons_y", "stiffness_class"},
}


@pytest.mark.parametrize("task", sorted(TASKS))
def test_drawn_reports_what_the_reset_drew(task):
    env = DecoSimEnv(task, render=False)
    draws = []
    for seed in (5, 6, 5):
        env.reset(seed=seed)
        draws.append(env.task.drawn(env.model))
    assert set(draws[0]) == DRAWN[task]
    assert draws[0] == draws[2]  # the same seed draws the same episode
    assert all(draws[0][k] != draws[1][k] for k in DRAWN[task])
    if task == "pick_place":  # the objects stand where the draw put them (they settle by a hair)
        block = env.data.xpos[env.task.block]
        assert abs(block[0] - draws[2]["block_x"]) < 2e-3 and abs(block[1] - draws[2]["block_y"]) < 2e-3
    ranges = {  # each draw inside the range its task module declares
        "pick_place": {"plate_x": PLATE_START_X, "plate_y": PLATE_START_Y, "block_x": BLOCK_START_X,
                       "block_y": BLOCK_START_Y, "block_yaw": (-0.5, 0.5)},
        "lid_press": {"box_x": BOX_X, "box_y": BOX_Y, "stop_stiffness": STOP_STIFFNESS},
        "plug_insert": {"socket_x": SOCKET_X, "socket_y": SOCKET_Y, "seat_depth": SEAT_DEPTH,
                        "friction": FRICTION},
        "probe_button": {"sample_x": SAMPLE_X, "sample_y": SAMPLE_Y, "buttons_x": BUTTONS_X, "buttons_y": BUTTONS_Y,
                         "stiffness_class": (0, len(CLASSES) - 1)},
    }[task]  # fmt: skip
    for draw in draws:
        assert all(lo <= draw[k] <= hi for k, (lo, hi) in ranges.items()), draw


@pytest.mark.parametrize(("task", "hidden"), [("lid_press", "stop_stiffness"), ("plug_insert", "seat_depth")])
def test_hidden_parameters_vary_while_the_cameras_see_the_same(task, hidden):
    """The lid's stop and the plug's seat change per episode; placed alike, the scenes render alike."""
    import mujoco

    env = DecoSimEnv(task, image_size=(48, 64))
    box = env.model.body("lid_box" if task == "lid_press" else "socket").id
    values, views = [], []
    for seed in range(4):
        env.reset(seed=seed)
        values.append(getattr(env.task, hidden))
        env.model.body_pos[box] = [0.3, -0.12, 0.0]  # the same place: only the hidden value differs
        mujoco.mj_forward(env.model, env.data)
        views.append(np.concatenate([env.render("left"), env.render("right")]))
    env.close()
    assert np.ptp(values) > 0.25 * np.mean(values)  # a wide range: no single push suits every episode
    for v in views[1:]:  # at most an edge pixel or two (the lid's rest sits a fraction of a mm higher)
        assert (np.abs(v.astype(int) - views[0]).max(-1) > 0).mean() < 1e-3


class Presser(ScriptedExpert):
    """Presses the lid onto its stop, then a fixed depth further, and lets go (a blind policy's move)."""

    depth = 0.0
    step: float | None = None  # m per control step past the stop (None: one smooth 12-step move)

    def script(self):
        task = self.env.task
        d = self.env.data
        above = d.xpos[task.lid].copy()
        above[0] -= 0.01
        above[2] = task.lid_top(d) + 0.06
        start = self.pose["right"][0]
        yield from self.move(
            10, right=(np.array([start[0], start[1], above[2]]), PALM_DOWN), right_hand=HAND_FLAT
        )
        yield from self.move(20, right=(above, PALM_DOWN))
        pos = above.copy()
        while d.qpos[task.qadr] > -LID_TRAVEL + 0.0003:  # down to the stop
            pos[2] -= 0.0008
            yield from self.move(1, right=(pos, PALM_DOWN))
        goal = pos.copy()
        goal[2] -= self.depth
        if self.step is None:
            yield from self.move(12, right=(goal, PALM_DOWN))
        else:  # at a constant speed, as the expert presses
            for _ in range(round(self.depth / self.step)):
                pos[2] -= self.step
                yield from self.move(1, right=(pos, PALM_DOWN))
        yield from self.hold(6)
        self.felt = float(np.asarray(self.obs[tactile_key("right")]).sum())
        yield from self.move(15, right=(above, PALM_DOWN))
        yield from self.hold(30)


def test_lid_latches_only_inside_its_band_and_jams_when_pressed_too_hard():
    env = DecoSimEnv("lid_press", render=False, max_steps=160)
    gentle = Presser(env)
    info = _rollout(env, gentle, seed=5)
    assert not info["success"] and info["stages_reached"] == [True, False, False]  # down, not latched
    assert env.data.qpos[env.task.qadr] > -0.002  # ... and it sprang back up
    assert gentle.felt > 0
    hard = Presser(env)
    hard.depth = 0.01  # far past the band
    info = _rollout(env, hard, seed=5)
    assert info["failure"] == "jammed" and env.task.peak_force > LATCH_FORCE[1]
    # Same episode, the touch expert: it presses until the pads feel the band, and lets go.
    assert _rollout(env, make_expert(env), seed=5)["success"]
    assert env.task.latched and LATCH_FORCE[0] <= env.task.peak_force <= LATCH_FORCE[1]


def _press_past_stop(stiffness: float, depth: float, step: float = 0.0002) -> tuple[list[float], dict]:
    """Down to the stop, then `depth` further at `step` m per control step, on a stop of `stiffness`:
    the press force of each control step past the stop, and the episode's end."""
    env = DecoSimEnv("lid_press", render=False, max_steps=400)
    presser = Presser(env)
    obs, info = env.reset(seed=5)
    env.model.tendon_stiffness[env.task.stop] = env.task.stop_stiffness = stiffness
    presser.reset()
    presser.depth, presser.step = depth, step
    forces = []
    while True:
        obs, _, terminated, truncated, info = env.step(presser.select_action(obs))
        if env.task.depth_past_stop(env.data) > 0:
            forces.append(env.task.press_force(env.data))
        if terminated or truncated:
            return forces, info


def test_lid_stop_is_sprung_so_touch_has_time_to_stop_the_press():
    """On the stiffest stop, pressed at the expert's slow speed, the force stays inside the latch's band
    for several control steps (time for a policy that executes a few actions of each chunk); a depth that
    latches one stop under- or over-presses another, so no fixed depth suits every episode."""
    forces, info = _press_past_stop(STOP_STIFFNESS[1], 0.006)
    lo, hi = LATCH_FORCE
    assert sum(lo <= f <= hi for f in forces) >= 4
    assert info["failure"] == "jammed"
    soft, _ = _press_past_stop(STOP_STIFFNESS[0], 0.006)
    assert max(soft) < lo  # the same depth on the softest stop does not reach the band


def test_plug_breaks_when_pushed_past_its_seat():
    env = DecoSimEnv("plug_insert", render=False)
    deep = make_expert(env, blind={"push_depth": 0.038, "push_step": 0.0004})
    env.reset(seed=3)
    assert env.task.seat_depth < 0.026
    info = _rollout(env, deep, seed=3)
    assert info["failure"] == "broken" and env.task.peak_force > BREAK_FORCE
    assert _rollout(env, make_expert(env), seed=3)["success"]


def test_a_blow_that_slams_the_plug_far_past_its_seat_breaks_the_pins_at_once():
    """Within one control step the palm is driven 3 cm down onto the cap: the plug ends the step more than
    IMPACT_FORCE's depth past its seat, and the pins break then, though the spring would push it back up
    before a second step; a gentler blow (1.5 cm) ends the step short of that depth, and breaks the pins by
    its speed alone."""
    from deco.sim.experts.base import ARM_SLICES, PALM_DOWN
    from deco.sim.record import touched

    env = DecoSimEnv("plug_insert", render=False)
    expert = make_expert(env)
    obs, _ = env.reset(seed=3)
    expert.reset()
    approach = []
    while not touched(obs):
        approach.append(expert.select_action(obs))
        obs, *_ = env.step(approach[-1])
    right, palm = ARM_SLICES["right"], expert.pose["right"][0]
    for drop, breaks in ((0.015, False), (0.03, True)):
        q, _ = expert.ik["right"].solve(expert.action[right].copy(), palm - [0, 0, drop], PALM_DOWN, iters=30)
        blow = approach[-1].copy()
        blow[right] = q
        env.reset(seed=3)
        for a in approach:
            env.step(a)
        _, _, terminated, _, info = env.step(blow)
        assert (env.task.seat_force(env.data) > IMPACT_FORCE) == breaks
        # both drive the plug onto its seat faster than SLAM_SPEED (0.25 and 0.46 m/s), which breaks it too
        assert info["measures"]["seat_speed"] > SLAM_SPEED
        assert terminated and info["failure"] == "broken"


def test_a_hammer_blow_breaks_the_pins_by_its_speed_where_a_fast_push_by_touch_does_not():
    """The sprung seat stops a 36 mm blow near the seat, so the plug need not end the step far past it; but it
    drives onto its seat faster than SLAM_SPEED and the pins break. The touch expert pushing at 5 mm per
    control step, twelve times its own speed, meets the seat slower than that and seats the plug."""
    env = DecoSimEnv("plug_insert", render=False)
    blow = make_expert(env, blind={"push_depth": 0.036, "push_step": 1.0})
    fast = make_expert(env)
    fast.push_step = 0.005
    slammed = 0
    for seed in range(200, 206):
        info = _rollout(env, blow, seed)
        speed = info["measures"]["seat_speed"]
        assert speed == env.task.seat_speed
        if speed > SLAM_SPEED:
            assert info["failure"] == "broken" and env.task.peak_force < IMPACT_FORCE
            slammed += 1
        info = _rollout(env, fast, seed)
        assert info["success"] and 0.1 < info["measures"]["seat_speed"] < SLAM_SPEED
    assert slammed >= 3


def test_plug_seat_is_sprung_so_touch_has_time_to_stop_the_push():
    """Past the seat the plug moves on and the force rises by SEAT_STIFFNESS, not at once: between the
    seat and the break lie several control steps of the expert's push, time for a policy that executes a
    few actions of each chunk to feel the seat and stop."""
    env = DecoSimEnv("plug_insert", render=False)
    deep = make_expert(env, blind={"push_depth": 0.038, "push_step": 0.0004})
    obs, _ = env.reset(seed=3)
    deep.reset()
    seat, steps = env.task.seat_depth, []
    while not env.task.broken:
        obs, *_ = env.step(deep.select_action(obs))
        spring = float(env.data.qfrc_spring[env.task.dadr])  # what MuJoCo's tendon spring pushes back with
        steps.append((env.task.travel(env.data), env.task.seat_force(env.data), spring))
    past = [s for s in steps if s[0] > seat]
    assert len(past) >= 8  # control steps from the seat to the break
    assert past[-1][0] - seat > 0.8 * BREAK_FORCE / SEAT_STIFFNESS  # the plug moved on past its seat
    # The task's seat force is the physics' (to the last substep's motion), and nothing pushes back above it.
    assert all(abs(f - spring) < 0.1 for _, f, spring in past)
    assert all(abs(spring) < 1e-9 for t, _, spring in steps if t < seat - 1e-4)


def test_touchdowns_count_each_time_the_hand_comes_back_onto_the_plug():
    """A hand lifted off the cap mid-push and brought down again has touched down twice; the steps in
    between are not pressed steps, and a palm left resting on the cap does not count as touching down."""
    env = DecoSimEnv("plug_insert", render=False)
    expert = make_expert(env)
    obs, info = env.reset(seed=3)
    expert.reset()
    actions = []
    while info["measures"]["pressed_steps"] < 5:
        actions.append(expert.select_action(obs))
        obs, _, _, _, info = env.step(actions[-1])
    assert info["measures"]["touchdowns"] == 1
    above = actions[-15]  # the slow push 10 steps before the palm met the cap, a few mm above it
    for _ in range(15):
        obs, _, _, _, info = env.step(above)
    assert info["measures"]["touchdowns"] == 1 and info["measures"]["pressed_steps"] == 5
    for _ in range(30):  # back down and resting there (its contact at the cap flickers)
        obs, _, _, _, info = env.step(actions[-1])
    assert info["measures"]["touchdowns"] == 2 and info["measures"]["pressed_steps"] > 5


def test_measures_record_how_deep_the_hand_pushed_beside_what_the_reset_drew():
    """`info["measures"]` follows the hidden mechanics: the touch expert pushes the plug as deep as its seat
    lies and the blind push as deep as its fixed depth wherever the seat lies; the lid's deepest press past
    its stop and its peak force are the task's own; `info["drawn"]` is `Task.drawn`."""
    env = DecoSimEnv("plug_insert", render=False)
    for seed in (3, 4):
        info = _rollout(env, make_expert(env), seed)
        assert info["drawn"] == env.task.drawn(env.model)
        m = info["measures"]
        assert env.task.seat_depth - 0.001 < m["deepest_travel"] < env.task.seat_depth + 0.004
        assert 0 < m["peak_seat_force"] == env.task.peak_force < BREAK_FORCE
        # one push, the palm on the cap from the first touch to the release
        assert m["touchdowns"] == 1 and m["pressed_steps"] > 20
    blind = make_expert(env, blind={"push_depth": 0.010, "push_step": 0.0004})
    deep = []
    for seed in (4, 7):  # seats 25.5 and 21.1 mm deep: the blind push stops short of both
        deep.append(_rollout(env, blind, seed)["measures"]["deepest_travel"])
        assert deep[-1] < env.task.seat_depth - 0.005
    assert max(deep) - min(deep) < 0.001
    zero = {
        "deepest_travel": 0.0,
        "peak_seat_force": 0.0,
        "seat_speed": 0.0,
        "touchdowns": 0.0,
        "pressed_steps": 0.0,
    }
    assert env.reset(seed=3)[1]["measures"] == zero

    env = DecoSimEnv("lid_press", render=False)
    info = _rollout(env, make_expert(env), 5)
    m = info["measures"]
    assert LATCH_FORCE[0] <= m["peak_press_force"] <= LATCH_FORCE[1]
    assert m["deepest_past_stop"] > 0 and info["drawn"]["stop_stiffness"] == env.task.stop_stiffness
    assert DecoSimEnv("pick_place", render=False).reset(seed=0)[1]["measures"] == {}


def test_touch_tracking_fits_the_push_depth_against_the_hidden_one(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    rng = np.random.default_rng(0)
    seats = rng.uniform(*SEAT_DEPTH, size=30)

    def report(name, deepest):
        episodes = [
            {
                "seed": i,
                "success": bool(i % 2),
                "drawn": {"seat_depth": float(s)},
                "measures": {"deepest_travel": float(d)},
            }
            for i, (s, d) in enumerate(zip(seats, deepest))
        ]
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps({"summary": {"task": "plug_insert"}, "episodes": episodes}))
        return path

    feels = report("feels", seats + 0.001)
    blind = report("blind", np.full(30, 0.010) + 1e-4 * rng.standard_normal(30))
    script = Path(__file__).parents[1] / "benchmarks" / "touch_tracking.py"
    out = tmp_path / "tracking.json"
    table = tmp_path / "tracking.md"
    subprocess.run([sys.executable, str(script), str(feels), str(blind), "--json", str(out), "--markdown",
                    str(table), "--labels", "feels", "blind"], capture_output=True, text=True, check=True)  # fmt: skip
    assert "| feels | 30 | 1.00 [1.00, 1.00] | 1.00 |" in table.read_text()
    rows = json.loads(out.read_text())["reports"]
    assert rows[str(feels)]["slope"] == pytest.approx(1.0) and rows[str(feels)]["r"] == pytest.approx(1.0)
    lo, hi = rows[str(feels)]["ci95"]
    assert lo == pytest.approx(1.0) and hi == pytest.approx(1.0)
    assert (
        abs(rows[str(blind)]["slope"]) < 0.05
        and rows[str(blind)]["ci95"][0] < 0 < rows[str(blind)]["ci95"][1]
    )
    assert sum(b["episodes"] for b in rows[str(blind)]["bins"]) == 30
    assert sum(b["successes"] for b in rows[str(feels)]["bins"]) == 15
    old = tmp_path / "old.json"  # a report written before the simulator recorded measures
    old.write_text(
        json.dumps({"summary": {"task": "plug_insert"}, "episodes": [{"seed": 0, "success": True}]})
    )
    run = subprocess.run([sys.executable, str(script), str(old)], capture_output=True, text=True)
    assert run.returncode != 0 and "lack drawn['seat_depth'] or measures['deepest_travel']" in run.stderr
    run = subprocess.run(
        [sys.executable, str(script), str(feels), "--labels", "a", "b"], capture_output=True, text=True
    )
    assert run.returncode != 0 and "--labels gives 2 names for 1 reports" in run.stderr
    run = subprocess.run(
        [sys.executable, str(script), str(feels), str(feels)], capture_output=True, text=True
    )
    assert run.returncode != 0 and "a report is given twice" in run.stderr


def test_blind_experts_never_see_the_taxels():
    env = DecoSimEnv("lid_press", render=False)
    blind = make_expert(env, blind={"press_depth": 0.002, "retry_scale": 1.5})
    obs, _ = env.reset(seed=0)
    blind.reset()
    blind.select_action(obs)
    assert not any(k.startswith("observation.tactile") for k in blind.obs)
    with pytest.raises(ValueError, match="missing"):
        make_expert(env, blind={"press_depth": 0.002})


def test_blind_sweep_tries_every_combination_on_its_own_seeds():
    assert blind_candidates("pick_place") == [{}]
    grid = EXPERTS["plug_insert"].blind_grid
    depths, speeds = grid["push_depth"], grid["push_step"]
    assert [(c["push_depth"], c["push_step"]) for c in blind_candidates("plug_insert")] == [
        (d, v) for d in depths for v in speeds
    ]
    sweep = sweep_blind("plug_insert", episodes=1)
    assert sweep.seed == SWEEP_SEED and len(sweep.rows) == len(depths) * len(speeds)
    best = max(ok for _, ok in sweep.rows)
    assert sweep.best == next(p for p, ok in sweep.rows if ok == best)
    assert "<- best" in sweep.table()
    assert run_blind("plug_insert", sweep.best, [SWEEP_SEED]) == best


def test_expert_action_layout():
    env = DecoSimEnv("lid_press", render=False)
    expert = make_expert(env)
    obs, _ = env.reset(seed=0)
    expert.reset()
    a = expert.select_action(obs)
    assert a.shape == (28,) and a.dtype == np.float32
    for _ in range(40):
        a = expert.select_action(obs)
        obs, *_ = env.step(a)
    np.testing.assert_allclose(a[RIGHT_HAND_SLICE], HAND_FLAT, atol=1e-6)
    assert np.abs(a[RIGHT_ARM_SLICE] - obs["observation.state"][RIGHT_ARM_SLICE]).max() < 0.2


def test_episode_conditions_splits_a_report_by_what_each_episode_drew(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    episodes = [
        {"seed": s, "stages": ["pushed", "seated", "released"], "stages_reached": [ok, ok, ok], "failure": f}
        for s, ok, f in ((0, True, None), (1, False, "timeout"), (2, False, "broken"))
    ]
    report = tmp_path / "eval_info.json"
    report.write_text(json.dumps({"summary": {"task": "plug_insert", "successes": 1}, "episodes": episodes}))
    script = Path(__file__).parents[1] / "benchmarks" / "episode_conditions.py"
    out = tmp_path / "conditions.json"
    run = subprocess.run([sys.executable, str(script), str(report), "--bins", "2", "--json", str(out)],
                         capture_output=True, text=True, check=True)  # fmt: skip
    assert "1/3 successes" in run.stdout
    rows = json.loads(out.read_text())["reports"][str(report)]
    env = DecoSimEnv("plug_insert", render=False)
    frictions = []
    for seed in range(3):
        env.reset(seed=seed)
        frictions.append(env.task.drawn(env.model)["friction"])
    by_friction = [r for r in rows if r["parameter"] == "friction"]
    assert by_friction[0]["range"][0] == pytest.approx(min(frictions))
    assert by_friction[-1]["range"][1] == pytest.approx(max(frictions))
    assert sum(r["episodes"] for r in by_friction) == 3
    assert sum(r["reached"]["released"] for r in by_friction) == 1
    assert sum(sum(r["failures"].values()) for r in by_friction) == 2


def test_arrival_budget_stops_a_slow_push_on_the_seat_and_not_a_fast_one(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parents[1] / "benchmarks" / "arrival_budget.py"
    out, readme = tmp_path / "budget.json", tmp_path / "budget.readme.json"
    args = ["--episodes", "2", "--speeds", "0.4", "12", "--every", "1", "8", "--json", str(out)]
    subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, check=True)
    rows = {(r["rule"], r["every"], r["speed_mm"]): r for r in json.loads(out.read_text())["rows"]}
    assert len(rows) == 8
    for rule in ("pads", "seat"):
        # the expert's push speed, deciding every step or every 8: seated and let go every time
        assert rows[rule, 1, 0.4]["successes"] == 2 and rows[rule, 8, 0.4]["successes"] == 2
        # 30 times faster, deciding every 8 steps: the plug passes its seat and breaks before any decision
        assert rows[rule, 8, 12.0]["successes"] == 0
        assert rows[rule, 8, 12.0]["failures"] == {"broken": 2}
    subprocess.run([sys.executable, str(script), "--from", str(out), "--readme", str(readme)], check=True)
    table = json.loads(readme.read_text())
    assert table["columns"][2:] == ["0.4 mm/step", "12 mm/step"]
    assert table["rows"][0][:3] == ["pads", "1", "2/2"] and table["rows"][-1][0] == "palm at first touch"
    assert "--episodes 2 --speeds 0.4 12 --every 1 8" in table["command"]


def test_pad_levels_the_sliding_plug_reads_the_same_at_four_times_the_speed(tmp_path):
    """benchmarks/pad_levels.py: the bore's friction is dry, so the touch expert pushing four times as fast
    reads about the same sliding force, below SEAT_LEVEL, and seats the plug either way (its rule is one
    frame above SEAT_LEVEL)."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parents[1] / "benchmarks" / "pad_levels.py"
    out = tmp_path / "levels.json"
    run = subprocess.run(
        [sys.executable, str(script), "--speeds", "0.4", "1.6", "--episodes", "1", "--json", str(out)],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    slow, fast = json.loads(out.read_text())["results"]
    assert slow["successes"] == fast["successes"] == 1, run.stdout
    assert slow["sliding_steps"] > 0 and fast["sliding_steps"] > 0
    assert fast["sliding_pads_n"][1] == pytest.approx(slow["sliding_pads_n"][1], rel=0.25)
    # at either speed one frame tells sliding from seated
    assert max(slow["sliding_pads_n"][2], fast["sliding_pads_n"][2]) < FRICTION[1] < SEAT_LEVEL
    # it lets go once the plug is home, at either speed
    assert (
        slow["releases"] == fast["releases"] == 1
        and slow["releases_unseated"] == fast["releases_unseated"] == 0
    )
    assert "1.6 mm/step" in run.stdout


@pytest.mark.parametrize("side", ["left", "right"])
def test_pick_place_grasp_holds_a_policys_centimetre_off_the_experts_aim(side):
    """Each palm aims at the middle of the window where its grasp holds (benchmarks/grasp_window.py), so the
    expert still drags the plate and places the block with either palm's aim 1.5 cm off in x and 1 cm in y
    (aimed as before, at the window's edge, a palm 1 cm nearer the plate or forward failed)."""
    env = DecoSimEnv("pick_place", render=False)
    for shift in ((0.015, 0.0), (-0.015, 0.0), (0.0, 0.01), (0.0, -0.01)):
        expert = make_expert(env)
        expert.aim_shift = {"left": (0.0, 0.0), "right": (0.0, 0.0), side: shift}
        info = _rollout(env, expert, 11)
        assert info["success"], (side, shift, info)


def test_grasp_window_prints_the_grid_of_successes():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parents[1] / "benchmarks" / "grasp_window.py"
    run = subprocess.run(
        [sys.executable, str(script), "--side", "right", "--seeds", "1", "--reach-cm", "0"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert "right palm: successes of 1 per aim shift" in run.stdout
    assert "every seed succeeds at 1 of 1 shifts, x 0..0 cm, y 0..0 cm" in run.stdout


def test_pick_place_expert_drags_the_plate_to_a_place_one_frame_shows():
    """The drag ends at PLATE_GOAL_Y wherever the plate started, not a fixed distance from its start (which a
    frame of the moved plate does not show)."""
    from deco.sim.tasks.pick_place import PLATE_GOAL_Y

    env = DecoSimEnv("pick_place", render=False)
    ends, starts = [], []
    for seed in (11, 12):
        expert = make_expert(env)
        info = _rollout(env, expert, seed)
        assert info["success"], info
        starts.append(env.task.plate_start[1])
        ends.append(env.data.xpos[env.task.plate][1])
    assert abs(starts[0] - starts[1]) > 0.02  # the draws differ (by 2.7 cm)
    assert ends == pytest.approx([PLATE_GOAL_Y, PLATE_GOAL_Y], abs=0.01)

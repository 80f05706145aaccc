import json
import os
import subprocess
import sys

ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}


def _command(out, vision_steps=2):
    args = ["quickstart", "--out", str(out), "--preset", "debug", "--tasks", "lid_press", "--demos", "1"]
    args += ["--vision-steps", str(vision_steps), "--plugin-steps", "2", "--eval-episodes", "1"]
    return [sys.executable, "-m", "deco", *args, "--image-size", "64", "64"]


def _quickstart(out):
    return subprocess.run(_command(out), capture_output=True, text=True, env=ENV, timeout=600)


def test_quickstart_pipeline_at_toy_size_through_the_cli(tmp_path):
    out = tmp_path / "qs"
    r = _quickstart(out)
    assert r.returncode == 0, r.stderr[-3000:]
    # It ends with the result table and the time of every step.
    assert "| DECO.p | `lid_press` |" in r.stdout and "| train:DECO |" in r.stdout and "| total |" in r.stdout
    report = (out / "report.md").read_text()
    for piece in (
        "Closed-loop success",
        "Wilson 95%",
        "DECO.p",
        "Inference latency",
        "loss_DECO.png",
        "## Time",
    ):
        assert piece in report, piece
    data = json.loads((out / "report.json").read_text())
    rows = {r["policy"]: r for r in data["rows"]}
    # with the control that says whether the adapter's gain is touch read at run time
    assert set(rows) == {"DECO", "DECO.p", "DECO.p, touch hidden"} and rows["DECO"]["eval"]["episodes"] == 1
    assert "| DECO.p, touch hidden | `lid_press` |" in report
    assert rows["DECO.p"]["trainable_params"] < rows["DECO.p"]["total_params"]
    assert (out / "loss_DECO.png").is_file() and (
        out / "runs" / "DECO.p" / "adapter" / "adapter.safetensors"
    ).is_file()
    assert list((out / "evals" / "DECO.p" / "lid_press" / "videos").glob("*.mp4"))
    # Run again: every step is kept, nothing is redone.
    again = _quickstart(out)
    assert again.returncode == 0 and again.stdout.count("done before, kept") == 6


def test_interrupted_quickstart_stops_as_a_whole_and_resumes(tmp_path):
    import signal
    import time

    out = tmp_path / "qs"
    cmd = _command(out, vision_steps=400)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV)
    deadline = time.time() + 300
    while time.time() < deadline and not (out / "runs" / "DECO" / "metrics.jsonl").is_file():
        time.sleep(0.5)
    time.sleep(2)
    proc.send_signal(signal.SIGINT)
    text, _ = proc.communicate(timeout=300)
    assert proc.returncode == 130, text[-3000:]
    assert "run the same command to resume" in text
    assert not (out / "runs" / "DECO.p").exists()  # the next stage did not start on a half-trained base
    assert (out / "runs" / "DECO" / "checkpoints" / "latest.json").is_file()

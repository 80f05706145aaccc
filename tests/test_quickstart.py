import json
import os
import subprocess
import sys

ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}


def test_quickstart_pipeline_at_toy_size_through_the_cli(tmp_path):
    out = tmp_path / "qs"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "deco",
            "quickstart",
            "--out",
            str(out),
            "--preset",
            "debug",
            "--demos",
            "3",
            "--vision-steps",
            "2",
            "--plugin-steps",
            "2",
            "--eval-episodes",
            "1",
            "--n-videos",
            "1",
        ],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    report = (out / "report.md").read_text()
    for piece in (
        "Closed-loop success",
        "Wilson 95%",
        "DECO.p",
        "Parameters",
        "Inference latency",
        "loss_vision.png",
    ):
        assert piece in report, piece
    data = json.loads((out / "report.json").read_text())
    assert set(data["evals"]) == {"vision", "plugin"}
    assert data["evals"]["vision"]["episodes"] == 1
    assert data["params"]["plugin"]["trainable"] < data["params"]["plugin"]["total"]
    assert (out / "loss_vision.png").is_file() and (
        out / "plugin" / "adapter" / "adapter.safetensors"
    ).is_file()
    assert list((out / "eval_plugin" / "videos").glob("*.mp4"))

"""Run feedback: a tqdm bar, TensorBoard scalars, metrics.jsonl, optional wandb and a loss-curve PNG."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm


class RunLogger:
    def __init__(
        self, out: Path, *, enabled: bool, wandb: bool = False, config: dict[str, Any] | None = None
    ) -> None:
        self.out, self.enabled = out, enabled
        self._tb = self._wandb = None
        self._metrics = None
        if not enabled:
            return
        out.mkdir(parents=True, exist_ok=True)
        self._metrics = open(out / "metrics.jsonl", "a")  # noqa: SIM115 (open for the whole run)
        from torch.utils.tensorboard import SummaryWriter

        self._tb = SummaryWriter(str(out / "tb"))
        if wandb:
            import wandb as wb  # optional: `pip install deco-policy[wandb]`

            self._wandb = wb.init(project="deco", dir=str(out), config=config)

    def progress(self, total: int, initial: int, enabled: bool = True) -> tqdm:
        return tqdm(
            total=total,
            initial=initial,
            desc="train",
            unit="step",
            disable=not (enabled and self.enabled),
            dynamic_ncols=True,
        )

    def scalars(self, step: int, values: dict[str, float]) -> None:
        if not self.enabled:
            return
        for k, v in values.items():
            self._tb.add_scalar(k, v, step)
        self._metrics.write(json.dumps({"step": step, **values}) + "\n")
        self._metrics.flush()
        if self._wandb is not None:
            self._wandb.log(values, step=step)

    def l1_per_step(self, step: int, values: list[float]) -> None:
        if self.enabled:
            self._metrics.write(json.dumps({"step": step, "val/l1_per_chunk_step": values}) + "\n")
            self._metrics.flush()

    def plot_losses(self) -> Path | None:
        if not self.enabled:
            return None
        return plot_loss_curve(self.out / "metrics.jsonl", self.out / "loss.png")

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()
        if self._metrics is not None:
            self._metrics.close()
        if self._wandb is not None:
            self._wandb.finish()
        self._tb = self._metrics = self._wandb = None


def read_metrics(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def plot_loss_curve(metrics: Path, out: Path) -> Path | None:
    rows = read_metrics(metrics)
    train = [(r["step"], r["train/loss"]) for r in rows if "train/loss" in r]
    val = [(r["step"], r["val/loss"]) for r in rows if "val/loss" in r]
    if not train:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(*zip(*train), label="train flow loss", lw=1)
    if val:
        ax.plot(*zip(*val), "o-", label="validation flow loss", ms=3)
    ax.set_xlabel("step")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out

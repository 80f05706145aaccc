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


def _smooth(values: list[float], window: int) -> list[float]:
    """Trailing moving average (the first points average what exists so far)."""
    out, total = [], 0.0
    for i, v in enumerate(values):
        total += v
        if i >= window:
            total -= values[i - window]
        out.append(total / min(i + 1, window))
    return out


def _run_title(metrics: Path) -> str:
    """ "Training loss: PRESET (STAGE stage)" from the run's config.json next to metrics.jsonl, if any."""
    try:
        cfg = json.loads((metrics.parent / "config.json").read_text())
    except (OSError, ValueError):
        return "Training loss"
    stage = (cfg.get("train") or {}).get("stage")
    preset = cfg.get("preset") or "run"
    return f"Training loss: {preset}" + (f" ({stage} stage)" if stage else "")


def plot_loss_curve(metrics: Path, out: Path, title: str | None = None) -> Path | None:
    """loss.png: the training flow loss per step (raw and smoothed) and the validation loss, log scale.

    The title defaults to the preset and stage in the run's config.json; the legend sits under the axes,
    where it cannot hide a curve.
    """
    rows = read_metrics(metrics)
    if not any("train/loss" in r for r in rows):
        return None
    import matplotlib.pyplot as plt

    fig = loss_figure(rows, title or _run_title(metrics))
    fig.savefig(out)
    plt.close(fig)
    return out


def loss_figure(rows: list[dict[str, Any]], title: str):  # type: ignore[no-untyped-def]
    """The matplotlib figure of plot_loss_curve, from metrics.jsonl rows (the caller closes it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

    train = [(r["step"], r["train/loss"]) for r in rows if "train/loss" in r]
    val = [(r["step"], r["val/loss"]) for r in rows if "val/loss" in r]

    steps, losses = zip(*train)
    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=100)
    ax.plot(steps, losses, lw=0.8, alpha=0.35, color="C0", label="train (per step)")
    window = max(1, len(losses) // 25)
    if window > 1:
        ax.plot(steps, _smooth(list(losses), window), lw=1.8, color="C0", label=f"train ({window}-step mean)")
    if val:
        ax.plot(*zip(*val), "o-", color="C1", lw=1.5, ms=4, label="validation (held-out episodes)")
    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(ScalarFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("optimiser step")
    ax.set_ylabel("flow loss (MSE of the velocity), log scale")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, frameon=False, fontsize=9)
    fig.tight_layout()
    return fig

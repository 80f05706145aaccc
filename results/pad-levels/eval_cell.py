"""The `contact` table's rows that no `deco bench learning` cell has: a checkpoint evaluated as an eval cell
of the contact-oversampling run (plug_insert, 100 seeds from 100,000, 96x128, batch 8, noise seed 0), with
4 actions per chunk or a temporal ensemble (a chunk every step), touch given or hidden.

    python results/pad-levels/eval_cell.py CKPT ADAPTER|- OUT [--ensemble COEFF] [--hide-touch] [--touch-scale S]

`--touch-scale S` multiplies every taxel the simulator reads by S (rounded, as the sensor rounds) before
anyone sees it: a diagnostic, not a recipe. With S = 0.45 (the demonstrations' sliding reading over the
adapter's own, 0.89 / 2.0 N) the adapter's sliding plug reads what the demonstrations' does.

The same as `deco eval --checkpoint CKPT [--adapter ADAPTER] --task plug_insert --episodes 100 --seed 100000
--image-size 96 128 --batch 8 --n-videos 0 [--temporal-ensemble-coeff COEFF | --n-action-steps 4]
[--hide-touch]`. The ensemble rows and DECO.ds's touch-hidden row ran earlier copies of this driver
with the same calls.
"""

import argparse
import functools
from pathlib import Path

from deco.eval.report import write_report
from deco.eval.rollout import checkpoint_policy, run_episodes

ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
ap.add_argument("checkpoint")
ap.add_argument("adapter", help="the adapter folder, or - for none")
ap.add_argument("out", type=Path)
ap.add_argument("--ensemble", type=float, default=None, help="temporal ensemble coefficient")
ap.add_argument("--hide-touch", action="store_true")
ap.add_argument("--touch-scale", type=float, default=None)
args = ap.parse_args()
if args.touch_scale is not None:
    import numpy as np

    from deco.sim.tactile import TactileHands

    read = TactileHands.read

    def scaled(self, model, data):
        return np.rint(read(self, model, data) * args.touch_scale).astype(np.float32)

    TactileHands.read = scaled
adapter = None if args.adapter == "-" else args.adapter
factory = functools.partial(
    checkpoint_policy,
    args.checkpoint,
    adapter,
    n_action_steps=1 if args.ensemble is not None else 4,
    temporal_ensemble_coeff=args.ensemble,
    hide_touch=args.hide_touch,
)
results = run_episodes(
    factory, "plug_insert", 100, 100_000, video_dir=None, n_videos=0, image_size=(96, 128), batch_size=8
)
extra = {
    "checkpoint": args.checkpoint,
    "adapter": adapter,
    "batch": 8,
    "hide_touch": args.hide_touch,
    "temporal_ensemble_coeff": args.ensemble,
    "touch_scale": args.touch_scale,
}
write_report(results, args.out, task="plug_insert", extra=extra)
print(sum(r.success for r in results), "/ 100")

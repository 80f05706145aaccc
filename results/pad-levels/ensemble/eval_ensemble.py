"""The `contact` table's ensemble rows: a checkpoint evaluated as a `deco bench learning` eval cell of the
contact-oversampling run does (plug_insert, 100 seeds from 100,000, 96x128, batch 8, noise seed 0), but
with a temporal ensemble (a chunk every step) in place of 4 actions per chunk.

    python results/pad-levels/ensemble/eval_ensemble.py CKPT ADAPTER|- OUT COEFF [hide]

The same as `deco eval --checkpoint CKPT [--adapter ADAPTER] --task plug_insert --episodes 100 --seed 100000
--image-size 96 128 --batch 8 --n-videos 0 --temporal-ensemble-coeff COEFF`.
"""

import functools
import sys
from pathlib import Path

from deco.eval.report import write_report
from deco.eval.rollout import checkpoint_policy, run_episodes

ckpt, adapter, out, coeff = (
    sys.argv[1],
    None if sys.argv[2] == "-" else sys.argv[2],
    Path(sys.argv[3]),
    float(sys.argv[4]),
)
hide = len(sys.argv) > 5 and sys.argv[5] == "hide"
factory = functools.partial(
    checkpoint_policy, ckpt, adapter, n_action_steps=1, temporal_ensemble_coeff=coeff, hide_touch=hide
)
results = run_episodes(
    factory, "plug_insert", 100, 100_000, video_dir=None, n_videos=0, image_size=(96, 128), batch_size=8
)
extra = {
    "checkpoint": ckpt,
    "adapter": adapter,
    "batch": 8,
    "hide_touch": hide,
    "temporal_ensemble_coeff": coeff,
}
write_report(results, out, task="plug_insert", extra=extra)
print(sum(r.success for r in results), "/ 100")

"""Scripted experts against their touch-blind versions on every DECO-Sim task, as a README table.

    python benchmarks/experts.py --out outputs/experts            # 100 episodes each, seeds 0..99
    python benchmarks/readme_tables.py experts outputs/experts/experts.readme.json

For each task it runs `deco sim expert --task T --episodes N --out OUT/expert_T` and the same with
`--blind` (which first sweeps the blind stand-ins on seeds from 1,000,000) into OUT/blind_T, skipping a
run whose eval_info.json exists, then writes OUT/experts.readme.json for `readme_tables.py`.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from deco.bench.learning import code_version
from deco.sim.tasks import TASKS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="outputs/experts")
    ap.add_argument("--episodes", type=int, default=100)
    args = ap.parse_args()
    out = Path(args.out)
    rows = []
    for task, cls in TASKS.items():
        info = {}
        for kind in ("expert", "blind"):
            run = out / f"{kind}_{task}"
            if not (run / "eval_info.json").is_file():
                cmd = [sys.executable, "-m", "deco", "sim", "expert", "--task", task]
                cmd += ["--episodes", str(args.episodes), "--out", str(run)]
                subprocess.run(cmd + (["--blind"] if kind == "blind" else []), check=True)
            info[kind] = json.loads((run / "eval_info.json").read_text())
        expert, blind = info["expert"]["summary"], info["blind"]["summary"]
        choice = (info["blind"].get("blind") or {}).get("best") or {}
        rows.append(
            [
                f"`{task}`",
                cls.touch,
                f"{expert['successes']}/{expert['episodes']}",
                f"{blind['successes']}/{blind['episodes']}",
                ", ".join(f"{k} {v:g}" for k, v in choice.items()) or "(reads no touch: the expert itself)",
            ]
        )
    readme = {
        "commit": code_version(),
        "date": time.strftime("%Y-%m-%d"),
        "command": f"python benchmarks/experts.py --episodes {args.episodes}",
        "columns": ["task", "touch", "expert", "touch-blind expert", "blind choice (best of the sweep)"],
        "rows": rows,
    }
    (out / "experts.readme.json").write_text(json.dumps(readme, indent=2))
    print(json.dumps(readme, indent=2))


if __name__ == "__main__":
    main()

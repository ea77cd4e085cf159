"""Inverse RL: apprenticeship learning on the sensor car, NEAT-IRL on the grid.

The MaxEnt section (EVD against the number of demonstrations on the object world, against
imitation 1.0.1's MCE IRL) is the `irl-evd` suite: ``apprentice bench irl-evd --peer
imitation=PYTHON``.

Apprenticeship section: ``benchmarks/irl_apprenticeship.py`` (no peer library implements it).
NEAT section: ``benchmarks/irl_neat.py`` (no peer library implements NEAT-IRL).

    python benchmarks/irl.py [--seeds 0,1,2,3,4] [--sections apprenticeship,neat]

Prints the tables and writes benchmarks/results/irl.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import torch

HERE = Path(__file__).resolve().parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--sections", default="apprenticeship,neat")
    parser.add_argument("--out", default=str(HERE / "results" / "irl.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    seeds = [int(s) for s in args.seeds.split(",")]
    sections = args.sections.split(",")
    record: dict[str, Any] = {
        "machine": platform.platform(),
        "python": sys.version.split()[0],
        "torch_threads": 1,
        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    if "apprenticeship" in sections:
        import irl_apprenticeship

        record["apprenticeship"] = irl_apprenticeship.run(seed=seeds[0])
        irl_apprenticeship.print_table(record["apprenticeship"])
    if "neat" in sections:
        import irl_neat

        record["neat"] = irl_neat.run(seeds=tuple(seeds))
        irl_neat.print_table(record["neat"], args.seeds)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=2, default=float) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

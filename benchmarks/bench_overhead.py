"""What `apprentice bench` costs per cell, and how it scales from one local Ray worker to two.

Two measurements, in one run, on this machine:

- Overhead per cell: the `noop` kind's cells do nothing; the suite is run with 1 and with 401
  cells on one local Ray worker, and the difference over the 400 extra cells is Ray's cost per
  cell (submitting it, scheduling it, shipping its suite and result, the driver writing its
  record to disk). Ray's start and stop are timed apart.
- Scaling: 40 small cells that each keep a core busy for `--spin` CPU seconds, run with 1 and
  with 2 local Ray workers (the whole `run_suite`, Ray's start included), beside what a user
  would write instead: a for-loop in one process, and a `multiprocessing.Pool` of 2.

    python benchmarks/bench_overhead.py [--spin 0.5] [--cells 40]

Prints a table and writes benchmarks/results/bench_overhead.json. Run it with nothing else on
the machine.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from apprentice.bench import Store, run_suite, suite_from_dict
from apprentice.bench.kinds import get

RESULTS = Path(__file__).parent / "results"


def noop_suite(cells: int, spin: float) -> Any:
    return suite_from_dict(
        {
            "name": "overhead",
            "title": "noop cells",
            "kind": "noop",
            "grid": {"seed": list(range(cells))},
            "settings": {"*": {"spin": spin}},
        }
    )


def timed_suite(cells: int, spin: float, workers: int) -> float:
    suite = noop_suite(cells, spin)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        outcome = run_suite(suite, suite.cells(), Store(tmp), workers=workers, progress=False)
        wall = time.perf_counter() - start
        assert outcome.ran == cells and outcome.failed == 0
    return wall


def _one(args: tuple[Any, Any]) -> dict[str, Any]:
    suite, cell = args
    return get("noop").run(suite, cell, None)


def timed_loop(cells: int, spin: float, processes: int) -> float:
    suite = noop_suite(cells, spin)
    work = [(suite, c) for c in suite.cells()]
    start = time.perf_counter()
    if processes == 1:
        for item in work:
            _one(item)
    else:
        with multiprocessing.get_context("fork").Pool(processes) as pool:
            pool.map(_one, work, chunksize=1)
    return time.perf_counter() - start


def timed_ray_start() -> float:
    import ray

    start = time.perf_counter()
    ray.init(
        address="local",
        num_cpus=1,
        include_dashboard=False,
        logging_level="ERROR",
        log_to_driver=False,
    )
    ray.shutdown()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--spin", type=float, default=0.5, help="CPU seconds per small cell")
    parser.add_argument("--cells", type=int, default=40)
    args = parser.parse_args()
    os.environ["APPRENTICE_QUIET"] = "1"
    n = args.cells
    start_stop = timed_ray_start()
    one = timed_suite(1, 0.0, 1)
    many = timed_suite(401, 0.0, 1)
    per_cell = (many - one) / 400
    ray1 = timed_suite(n, args.spin, 1)
    ray2 = timed_suite(n, args.spin, 2)
    loop = timed_loop(n, args.spin, 1)
    pool = timed_loop(n, args.spin, 2)
    rows = {
        "ray start + stop (s)": start_stop,
        "overhead per cell, empty cells, 1 worker (s)": per_cell,
        f"{n} cells of {args.spin} CPU s: for-loop, 1 process (s)": loop,
        f"{n} cells: multiprocessing.Pool(2) (s)": pool,
        f"{n} cells: apprentice bench, 1 Ray worker (s)": ray1,
        f"{n} cells: apprentice bench, 2 Ray workers (s)": ray2,
        "2 workers / 1 worker": ray2 / ray1,
        "2 workers / multiprocessing.Pool(2)": ray2 / pool,
        "1 worker / for-loop": ray1 / loop,
    }
    table = Table(title=f"apprentice bench on {os.cpu_count()} cores")
    table.add_column("measure")
    table.add_column("value", justify="right")
    for k, v in rows.items():
        table.add_row(k, f"{v:.3f}")
    Console().print(table)
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / "bench_overhead.json"
    meta = {"machine": platform.processor() or platform.machine(), "cores": os.cpu_count()}
    out.write_text(json.dumps({"meta": meta, "args": vars(args), "rows": rows}, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()

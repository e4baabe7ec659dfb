"""The block QP's sparse LDLᵀ (cpp/src/sparse_ldlt.hpp) against Eigen's AMD ordering +
SimplicialLDLT (what the block QP used before) on the base matrices M_BB that the crowd
controller of bench/bench_crowd.py factors (N = 100 and 1000, ring start and dense disc).

    BENCH=1 bash scripts/dev-build.sh
    PYTHONPATH=src python3 bench/bench_ldlt.py [--reps 3] [--limit 300]

The controller runs its closed loop in C++ (teamstack_bench.crowd_factor_comparison) and
the base matrices of every stride-th block-QP solve are recorded; on each, four
factorizations are timed (best of --reps, orderings included): teamstack's LDLᵀ as the
controller now runs it (minimum degree on a solve's first base, that rank order on its later
bases), the same matrices as the block QP factored them before (Eigen's AMD on a solve's first
base, that rank order later, SimplicialLDLT<NaturalOrdering> on the permuted triplets),
teamstack's LDLᵀ with a fresh minimum degree on every base, and Eigen's setFromTriplets +
SimplicialLDLT<AMDOrdering>::compute on every base. nnz(L) counts the strictly lower part.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import bench_ext, machine_info  # noqa: E402
from bench_crowd import _crowd_controller, _crowd_start  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=3, help="timed repetitions per matrix (best kept)")
    ap.add_argument("--limit", type=int, default=300, help="base matrices recorded per run")
    args = ap.parse_args()
    ext, why = bench_ext()
    if ext is None:
        print(why)
        sys.exit(1)
    lines = machine_info() + [f"load average at start: {os.getloadavg()[0]:.1f}", "",
                              "| N | start | steps | bases factored (recorded) | rows mean / max | "
                              "nnz(L) now | nnz(L) before | time now [µs/base] | time before [µs/base] | "
                              "nnz(L) fresh min. degree | nnz(L) fresh Eigen AMD | "
                              "time fresh min. degree + factor [µs/base] (ordering alone) | "
                              "time fresh Eigen AMD + SimplicialLDLT [µs/base] |",
                              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    jobs = [(n, label) for n in (100, 1000) for label in ("ring start", "dense disc")]
    for n, label in tqdm(jobs, desc="crowds"):
        steps = 300 if n == 100 else 150
        q0, goals = _crowd_start(n, "ring" if label == "ring start" else "disc")
        th = np.arctan2(goals[:, 1] - q0[:, 1], goals[:, 0] - q0[:, 0])
        c = _crowd_controller(n, q0, goals)
        # a first pass counts the bases, so that the recorded ones spread over the whole run
        seen = ext.crowd_factor_comparison(c, np.ascontiguousarray(q0.ravel()), np.ascontiguousarray(th), steps,
                                           stride=1 << 30, limit=1, reps=1)["seen"]
        stride = max(1, int(seen) // args.limit)  # in solves: about `limit` bases recorded
        c = _crowd_controller(n, q0, goals)
        r = ext.crowd_factor_comparison(c, np.ascontiguousarray(q0.ravel()), np.ascontiguousarray(th), steps,
                                        stride=stride, limit=args.limit, reps=args.reps)
        b = max(r.get("bases", 0.0), 1.0)
        lines.append(f"| {n} | {label} | {steps} | {int(r['seen'])} ({int(r.get('bases', 0))}) | "
                     f"{r.get('rows_sum', 0) / b:.0f} / {r.get('rows_max', 0):.0f} | "
                     f"{r.get('nnz_used', 0) / b:.0f} | {r.get('nnz_before', 0) / b:.0f} | "
                     f"{r.get('us_used', 0) / b:.1f} | {r.get('us_before', 0) / b:.1f} | "
                     f"{r.get('nnz_md_fresh', 0) / b:.0f} | {r.get('nnz_eigen_amd', 0) / b:.0f} | "
                     f"{r.get('us_md_fresh', 0) / b:.1f} ({r.get('us_md_only', 0) / b:.1f}) | "
                     f"{r.get('us_eigen_amd', 0) / b:.1f} |")
    lines += ["", "nnz(L) and times are means per recorded base matrix; "
              f"load average at end: {os.getloadavg()[0]:.1f}"]
    print("\n".join(lines))


if __name__ == "__main__":
    main()

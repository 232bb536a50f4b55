"""The Pareto kernels against moocore: `mofql.pareto.hypervolume` / `non_dominated` beside
moocore's public functions, side by side in one process, medians of repeated calls, on
three kinds of point sets (one of them adversarial).

    .venv/bin/python -m benchmarks.run --only kernels report
"""

from __future__ import annotations

import numpy as np

from benchmarks.timing import median_seconds

SIZES = (25, 50, 500, 2500, 10000)


def uniform_cube(n: int, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(0.0, 1.0, size=(n, 3))


def spherical_front(n: int, rng: np.random.Generator) -> np.ndarray:
    """Points on the positive octant of the unit sphere: every one non-dominated."""
    points = np.abs(rng.normal(size=(n, 3)))
    return points / np.linalg.norm(points, axis=1, keepdims=True)


def staircase_front(n: int, rng: np.random.Generator) -> np.ndarray:
    """Adversarial: a 2-D staircase (x rising, y falling) whose z order zigzags, so that in
    z-descending order each point lands at a different end of a flat staircase array."""
    t = np.arange(n, dtype=float)
    z = np.where(t % 2 == 0, t, n - t) / n
    return np.column_stack([t / n, 1.0 - t / n, z])[rng.permutation(n)]


DISTRIBUTIONS = {
    "uniform cube": uniform_cube,
    "spherical front": spherical_front,
    "staircase (adversarial)": staircase_front,
}


def bench_kernels() -> list[dict]:
    import moocore

    from mofql.pareto import hypervolume, non_dominated

    rng = np.random.default_rng(2024)
    rows = []
    for name, make in DISTRIBUTIONS.items():
        for n in SIZES:
            points = make(n, rng)
            reference = np.zeros(3) - (1.0 if name.startswith("staircase") else 0.0)
            ours_hv = hypervolume(points, reference)
            theirs_hv = moocore.hypervolume(points, ref=reference, maximise=True)
            ours_nd = non_dominated(points)
            theirs_nd = points[moocore.is_nondominated(points, maximise=True)]
            agree_hv = abs(ours_hv - theirs_hv) <= 1e-9 * abs(theirs_hv)
            agree_nd = {tuple(p) for p in ours_nd} == {tuple(p) for p in theirs_nd}
            t_ours_hv = median_seconds(lambda p=points, r=reference: hypervolume(p, r))
            t_moo_hv = median_seconds(
                lambda p=points, r=reference: moocore.hypervolume(p, ref=r, maximise=True)
            )
            t_ours_nd = median_seconds(lambda p=points: non_dominated(p))
            t_moo_nd = median_seconds(lambda p=points: p[moocore.is_nondominated(p, maximise=True)])
            row = {
                "distribution": name,
                "n": n,
                "hv_ours_us": t_ours_hv * 1e6,
                "hv_moocore_us": t_moo_hv * 1e6,
                "nd_ours_us": t_ours_nd * 1e6,
                "nd_moocore_us": t_moo_nd * 1e6,
                "front_size": len(ours_nd),
                "hv_agrees": bool(agree_hv),
                "nd_agrees": bool(agree_nd),
            }
            rows.append(row)
            print(
                f"{name:24s} n={n:5d}  hypervolume {row['hv_ours_us']:9.1f} us vs "
                f"{row['hv_moocore_us']:9.1f} us   non_dominated {row['nd_ours_us']:9.1f} us "
                f"vs {row['nd_moocore_us']:9.1f} us   agree {agree_hv and agree_nd}",
                flush=True,
            )
    return rows


def kernels_section(rows: list[dict]) -> list[str]:
    lines = [
        "## Pareto kernels against moocore",
        "",
        "`mofql.pareto.hypervolume(points, reference)` and `non_dominated(points)` "
        "against `moocore.hypervolume(points, ref, maximise=True)` and "
        "`points[moocore.is_nondominated(points, maximise=True)]`, both through their "
        "public Python functions (input validation included), in one process. "
        "Ratio = moocore time / ours (above 1: ours is faster). Results agree: "
        "hypervolume to 1e-9 relative, identical non-dominated sets.",
        "",
        "| points | n | front | hypervolume ours (us) | moocore (us) | ratio | "
        "non_dominated ours (us) | moocore (us) | ratio | agree |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['distribution']} | {r['n']} | {r['front_size']} | "
            f"{r['hv_ours_us']:.1f} | {r['hv_moocore_us']:.1f} | "
            f"{r['hv_moocore_us'] / r['hv_ours_us']:.2f} | {r['nd_ours_us']:.1f} | "
            f"{r['nd_moocore_us']:.1f} | {r['nd_moocore_us'] / r['nd_ours_us']:.2f} | "
            f"{'yes' if r['hv_agrees'] and r['nd_agrees'] else 'NO'} |"
        )
    lines.append("")
    return lines

"""The synthetic fronts of the paper's figure "Hypervolume and Pareto front of different
data types" (docs/algorithm.md, "Where each equation lives"): points on a convex surface,
a plane or a concave surface, mixed with points below it. Non-dominated filtering must
return exactly the surface part."""

from __future__ import annotations

import numpy as np

KINDS = ("convex", "plane", "concave")


def surface_height(kind: str, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """z of the surface over (x, y)."""
    if kind == "convex":  # the sphere x^2 + y^2 + z^2 = 1, bulging away from the origin
        return np.sqrt(1 - x**2 - y**2)
    if kind == "plane":  # x + y + z = 1
        return 1 - x - y
    if kind == "concave":  # the sphere around (1, 1, 1), bulging toward the origin
        return 1 - np.sqrt(1 - (1 - x) ** 2 - (1 - y) ** 2)
    raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")


def _inside(kind: str, x: float, y: float) -> bool:
    if kind == "plane":
        return x + y < 0.98
    if kind == "convex":
        return x**2 + y**2 < 0.96
    return (1 - x) ** 2 + (1 - y) ** 2 < 0.96


def synthetic_points(
    kind: str, n: int = 500, on_surface: int = 150, seed: int = 9
) -> tuple[np.ndarray, np.ndarray]:
    """`(points, surface)`: `n` shuffled points of which `on_surface` lie on the surface
    (the front) and the rest strictly below it (each a surface point scaled down)."""
    surface_height(kind, np.array(0.5), np.array(0.5))  # refuses an unknown kind
    rng = np.random.default_rng(seed)
    surface: list[list[float]] = []
    while len(surface) < on_surface:
        x, y = rng.uniform(0.02, 0.98, size=2)
        if not _inside(kind, x, y):
            continue
        z = float(surface_height(kind, np.array(x), np.array(y)))
        if z > 0.01:
            surface.append([x, y, z])
    front = np.array(surface)
    below = front[rng.integers(0, on_surface, size=n - on_surface)] * rng.uniform(
        0.2, 0.97, size=(n - on_surface, 1)
    )
    return np.vstack([front, below])[rng.permutation(n)], front

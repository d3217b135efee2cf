"""Per-axis k-means discretisation of continuous actions (the paper's Appendix E-D).

Shared by the LIBERO converter (``--discretize_k``, which replaces the actions) and the
vocabulary converter (which labels each frame with the nearest discretised action).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from sklearn.cluster import KMeans


def fit_discretizer(actions: np.ndarray, k: int, seed: int) -> list[np.ndarray]:
    """Per-axis k-means centres (fewer where an axis has fewer distinct values, e.g. the gripper)."""
    centres = []
    for axis in range(actions.shape[1]):
        values = actions[:, axis : axis + 1]
        clusters = min(k, len(np.unique(values)))
        model = KMeans(n_clusters=clusters, n_init=4, random_state=seed).fit(values)
        centres.append(np.sort(model.cluster_centers_.ravel()))
    return centres


def discretize(actions: np.ndarray, centres: list[np.ndarray]) -> np.ndarray:
    """Each value replaced by its axis's nearest centre."""
    return np.stack([c[np.abs(actions[:, [i]] - c[None]).argmin(axis=1)] for i, c in enumerate(centres)], axis=1)


def distinct_texts(actions: np.ndarray, describe: Callable[[np.ndarray, int], str]) -> list[str]:
    """One text per row of ``actions`` (distinct rows), with the fewest decimals (1 to 5) that keep
    the texts distinct; ``describe(action, decimals)`` words one action."""
    for decimals in range(1, 6):
        texts = [describe(action, decimals) for action in actions]
        if len(set(texts)) == len(texts):
            return texts
    raise ValueError("distinct discretised actions that no 5-decimal wording tells apart")

"""Task codes as 2-D points, for the embedding figures (Figs. 2 and 6).

Embeddings: every episode's code of the set is one point; t-SNE (``sklearn.manifold.TSNE``, exact gradient,
``init="pca"``, ``random_state`` fixed, perplexity ``min(30, (n − 1)/3)``) on one seed's codes (the lowest
seed unless one is given; codes of two seeds live in different spaces), run with one BLAS/OpenMP thread; PCA
when there are fewer than 5 points.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes

from benchmark.analysis.run_codes import RunCodes
from benchmark.common.errors import ConfigError


def embed_codes(z: np.ndarray, embedding: str = "tsne", random_state: int = 0) -> np.ndarray:
    """Codes [n, L] -> 2-D points [n, 2], deterministically (module docstring, "Embeddings").

    ``embedding`` is ``tsne`` or ``pca``; t-SNE falls back to PCA below 5 points. Identical codes (or a single
    point) map to the origin; a one-dimensional code is padded with a zero column.
    """
    from sklearn.decomposition import PCA
    from sklearn.manifold import TSNE
    from threadpoolctl import threadpool_limits

    if embedding not in ("tsne", "pca"):
        raise ConfigError("embedding", "unknown embedding", got=embedding, allowed=("tsne", "pca"))
    x = np.asarray(z, dtype=np.float64)
    n = len(x)
    if n == 0:
        return np.zeros((0, 2))
    x = x.reshape(n, -1)
    if n < 2 or np.all(np.ptp(x, axis=0) == 0):
        return np.zeros((n, 2))
    if x.shape[1] < 2:
        x = np.hstack([x, np.zeros((n, 2 - x.shape[1]))])
    with threadpool_limits(limits=1):
        if embedding == "tsne" and n >= 5:
            tsne = TSNE(n_components=2, perplexity=min(30.0, (n - 1) / 3.0), init="pca", learning_rate="auto",
                        method="exact", random_state=random_state, max_iter=1000)
            return np.asarray(tsne.fit_transform(x), dtype=np.float64)
        points = PCA(n_components=min(2, n, x.shape[1]), svd_solver="full").fit_transform(x)
    if points.shape[1] < 2:
        points = np.hstack([points, np.zeros((n, 2 - points.shape[1]))])
    return np.asarray(points, dtype=np.float64)


def _pick_run(runs: Sequence[RunCodes], method: str, family: str, set_name: str,
              seed: int | None) -> RunCodes | None:
    """The run of ``method`` on ``family`` with rows in ``set_name``: seed ``seed``, else the lowest seed."""
    candidates = sorted((r for r in runs if r.method == method and r.family == family and set_name in r.sets),
                        key=lambda r: r.seed)
    if seed is not None:
        candidates = [r for r in candidates if r.seed == seed]
    return candidates[0].select([set_name]) if candidates else None


def _embedding_axes(ax: Axes, embedding: str) -> None:
    name = "t-SNE" if embedding == "tsne" else "PC"
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_xlabel(f"{name} 1", labelpad=1)
    ax.set_ylabel(f"{name} 2", labelpad=1)

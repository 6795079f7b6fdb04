"""
Levels of detail of one page by agglomerative clustering (thesis 3.2.2).

One dendrogram per page (fastcluster's stored-data ``linkage_vector``, no n² matrix) is cut at
2^l Å for l = 1 .. 6; a last level holds one sphere for the whole page. Level 0 is the atoms.

* A cluster's centre is the mean of its atoms; its radius follows one of :data:`RADIUS_RULES`
  (``--radius-rule``): ``volume`` (the default), the sphere of the atoms' summed volumes
  (R³ = Σ r³); thesis eq. 3.2, the mean over its atoms of (distance to the centre + atom
  radius), which inflates volume (2-3 overlapping atoms get a sphere around all of them); or
  ``area``, of their summed cross-sections (R² = Σ r²). The sums are exact for atoms that
  neither overlap nor hide one another, and keep the atoms' volume (area) in the level as a
  whole because a level's spheres overlap one another as the atoms do; coincident atoms
  count as disjoint. The last level's sphere, whatever the rule, covers every atom and every
  sphere of the level below.
* Every point of level l has a parent in level l + 1 (its index there) and each parent has one
  heir among its children: the child closest to the parent's centre.
* Centroid and median linkage can merge below an earlier merge (an inversion). Heights are made
  monotone by taking, for every merge, the largest height in its subtree, so that cuts at
  growing heights always give nested clusters.
* Each level records its geometric error: ``|p_i - c| + |R - r_i|`` for atom ``(p_i, r_i)`` in
  the sphere ``(c, R)`` that stands for it is the Hausdorff distance between the two balls, so
  the largest value over the page bounds the Hausdorff distance (Å) between the union of the
  atoms and the union of the level's spheres, for any radius R: every atom lies within that
  distance of its own sphere and every point of a sphere within it of any one of its atoms.
  It is computed from the R of the rule in use. The mean is the typical deviation.
* Each level records, too, its mean displacement: the mean over the atoms of ``|p_i - c|``, how
  far an atom's centre lies from its sphere's: what Auto counts (``molod_addon/core/lod.py``;
  docs/benchmarks.md, "Coarse levels where Auto draws them").
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["METHODS", "CUTOFFS", "RADIUS_RULES", "DEFAULT_RADIUS_RULE", "Level", "page_levels"]

#: fastcluster linkages that work on stored data (coordinates) without a distance matrix.
METHODS = ("centroid", "median", "ward", "single")
#: Cut heights of levels 1..6 in Å (level 0 is the atoms, level 7 one sphere per page).
CUTOFFS = tuple(float(2**level) for level in range(1, 7))
#: The finest level is clustered in octree blocks of at most this many atoms.
FINEST_BLOCK_ATOMS = 4096
#: How a cluster's radius follows from its atoms (see the module docstring).
RADIUS_RULES = ("volume", "eq3.2", "area")
#: The rule a build uses unless asked otherwise; chosen from `make bench-levels`
#: (docs/benchmarks.md): on 1sva it has the best SSIM, silhouette and volume IoU against the
#: converged reference and the atoms at levels 1-4 (molod preprocess < 0.3 used eq3.2).
DEFAULT_RADIUS_RULE = "volume"


@dataclass(frozen=True)
class Level:
    """
    One level of detail of one page.

    Attributes
    ----------
    position : ndarray, dtype=float64, shape=(m, 3), Å
    radius : ndarray, dtype=float64, shape=(m,), Å
    parent : ndarray, dtype=int64, shape=(m,)
        Index of each point's parent in the next coarser level (0 on the last level).
    heir : ndarray, dtype=bool, shape=(m,)
        Whether the point is its parent's heir (False on the last level).
    atom : ndarray, dtype=int64, shape=(m,)
        A representative atom of each point (index within the page), found by following heirs
        down to level 0; later stages colour a point by it.
    error_max, error_mean : float
        Largest and mean ``|p_i - c| + |R - r_i|`` over the page's atoms, Å.
    displacement_mean : float
        Mean ``|p_i - c|`` over the page's atoms, Å.
    """

    position: np.ndarray
    radius: np.ndarray
    parent: np.ndarray
    heir: np.ndarray
    atom: np.ndarray
    error_max: float
    error_mean: float
    displacement_mean: float


def page_levels(position, radius, method="centroid", cutoffs=CUTOFFS,
                block_atoms=FINEST_BLOCK_ATOMS, radius_rule=DEFAULT_RADIUS_RULE):
    """
    Build all levels of detail of one page.

    Parameters
    ----------
    position : ndarray, dtype=float, shape=(n, 3)
        Atom centres in Å, n >= 1.
    radius : ndarray, dtype=float, shape=(n,)
        Atom radii in Å.
    method : str
        One of :data:`METHODS`.
    cutoffs : sequence of float
        Increasing cut heights in Å, one per level between the atoms and the last level.
    block_atoms : int
        Size of the blocks in which the finest level is clustered.
    radius_rule : str
        One of :data:`RADIUS_RULES`: how a cluster's radius follows from its atoms.

    Returns
    -------
    list of Level
        ``len(cutoffs) + 2`` levels, the atoms first.
    """
    if method not in METHODS:
        raise ValueError(f"unknown clustering method '{method}' (choose from {', '.join(METHODS)})")
    if radius_rule not in RADIUS_RULES:
        raise ValueError(f"unknown radius rule '{radius_rule}' "
                         f"(choose from {', '.join(RADIUS_RULES)})")
    position = np.asarray(position, dtype=np.float64)
    radius = np.asarray(radius, dtype=np.float64)
    n = len(position)
    # cluster of each atom per level, shape (len(cutoffs) + 2, n)
    finest = _block_labels(position, method, cutoffs[0], block_atoms)
    finest_centre = _means(finest, position)
    coarser = _cut_labels(finest_centre, method, cutoffs[1:])[:, finest]
    labels = np.vstack([np.arange(n)[None], finest[None], coarser, np.zeros((1, n), np.int64)])
    labels = np.array([_renumber(label) for label in labels])
    centres, radii, errors = _spheres(labels, position, radius, radius_rule)
    return _linked_levels(labels, centres, radii, errors)


def _spheres(labels, position, radius, rule="eq3.2"):
    """Centre, radius and (largest error, mean error, mean displacement) of each cluster of
    every level, from the cluster of each atom per level (`labels`, (n_levels, n)): the atoms
    themselves at level 0, the clusters' radii by `rule`, the last level one sphere around
    everything below it."""
    centres, radii, errors = [], [], []
    for level, label in enumerate(labels):
        centre = _means(label, position)
        distance = np.linalg.norm(position - centre[label], axis=1)
        if level == len(labels) - 1:
            below = np.linalg.norm(centres[-1] - centre, axis=1) + radii[-1]
            sphere = np.array([max((distance + radius).max(), below.max())])
        elif level == 0:
            sphere = radius.copy()
        else:
            sphere = _cluster_radius(rule, label, distance, radius)
        # the Hausdorff distance of each atom's ball to its cluster's sphere of radius `sphere`
        error = distance + np.abs(sphere[label] - radius)
        centres.append(centre)
        radii.append(sphere)
        errors.append((float(error.max()), float(error.mean()), float(distance.mean())))
    return centres, radii, errors


def _cluster_radius(rule, label, distance, radius):
    """Radius (Å, shape (k,)) of each cluster 0..k-1 by `rule`, from the cluster of each atom
    (`label`, (n,)), each atom's distance to its cluster's centre (Å, (n,)) and its radius
    (Å, (n,))."""
    if rule == "eq3.2":
        return np.bincount(label, distance + radius) / np.bincount(label)
    if rule == "volume":
        return np.cbrt(np.bincount(label, radius**3))
    return np.sqrt(np.bincount(label, radius**2))  # "area"


def _linked_levels(labels, centres, radii, errors):
    """The :class:`Level` list: each point's parent in the next level, the heir of each
    parent (its nearest child) and each point's representative atom."""
    levels = []
    atom = np.arange(labels.shape[1])
    for level, label in enumerate(labels):
        if level + 1 < len(labels):
            first = _first_member(label)
            parent = labels[level + 1][first]
            distance = np.linalg.norm(centres[level] - centres[level + 1][parent], axis=1)
            heir = _closest_per_group(parent, distance)
        else:
            parent = np.zeros(len(centres[level]), np.int64)
            heir = np.zeros(len(centres[level]), bool)
        if level > 0:
            # the representative atom of a cluster is that of its heir child
            previous = levels[-1]
            heir_child = np.empty(len(centres[level]), np.int64)
            heir_child[previous.parent[previous.heir]] = np.flatnonzero(previous.heir)
            atom = previous.atom[heir_child]
        levels.append(Level(centres[level], radii[level], parent, heir, atom, *errors[level]))
    return levels


def _block_labels(position, method, cutoff, block_atoms):
    """Clusters at `cutoff` of each block of at most `block_atoms` atoms; shape (n,)."""
    from .octree import build_pages

    order, starts, _ = build_pages(position, block_atoms)
    label = np.empty(len(position), np.int64)
    offset = 0
    for start, stop in zip(starts[:-1], starts[1:]):
        block = order[start:stop]
        block_label = _cut_labels(position[block], method, [cutoff])[0]
        label[block] = block_label + offset
        offset += block_label.max() + 1
    return label


def _means(label, values):
    """Mean of `values` (shape (n, 3)) per label 0..k-1; shape (k, 3)."""
    count = np.bincount(label)
    return np.stack([np.bincount(label, values[:, k]) for k in range(3)], 1) / count[:, None]


def _cut_labels(position, method, cutoffs):
    """Cluster label of each atom for each cut height; shape (len(cutoffs), n), labels
    numbered by their first atom."""
    import fastcluster

    n = len(position)
    if n == 1:
        return np.zeros((len(cutoffs), 1), np.int64)
    linkage = fastcluster.linkage_vector(position, method=method)
    left = linkage[:, 0].astype(np.int64)
    right = linkage[:, 1].astype(np.int64)
    height = _monotone_heights(left, right, linkage[:, 2], n)

    # parent of every node of the dendrogram: leaves 0..n-1, merge i is node n + i
    parent = np.empty(2 * n - 1, np.int64)
    parent[left] = np.arange(n, 2 * n - 1)
    parent[right] = np.arange(n, 2 * n - 1)
    parent[-1] = 2 * n - 2
    node_height = np.concatenate([np.full(n, -np.inf), height])
    labels = np.empty((len(cutoffs), n), np.int64)
    for i, cutoff in enumerate(cutoffs):
        # Climb while the parent merge lies below the cut; heights are monotone, so the merges
        # under the cut form a prefix of every path to the root. Pointer doubling climbs in
        # log2(depth) vectorised steps.
        up = np.where(node_height[parent] <= cutoff, parent, np.arange(2 * n - 1))
        while True:
            jumped = up[up]
            if np.array_equal(jumped, up):
                break
            up = jumped
        labels[i] = _renumber(up[:n])
    return labels


def _monotone_heights(left, right, height, n):
    """Height of each merge raised to the largest height in its subtree."""
    height = height.copy()
    left_merge, right_merge = left - n, right - n
    left_inner, right_inner = left_merge >= 0, right_merge >= 0
    while True:
        below = np.full(len(height), -np.inf)
        below[left_inner] = height[left_merge[left_inner]]
        below[right_inner] = np.maximum(below[right_inner], height[right_merge[right_inner]])
        raised = np.maximum(height, below)
        if np.array_equal(raised, height):
            return height
        height = raised


def _renumber(label):
    """Labels 0..k-1 in the order of each cluster's first member."""
    _, first, inverse = np.unique(label, return_index=True, return_inverse=True)
    rank = np.empty(len(first), np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    return rank[inverse]


def _first_member(label):
    """Index of the first element of each label 0..k-1."""
    return np.unique(label, return_index=True)[1]


def _closest_per_group(group, distance):
    """Mask of the element of smallest `distance` in each group (the first one on ties)."""
    order = np.lexsort((np.arange(len(group)), distance, group))
    chosen = np.zeros(len(group), bool)
    leading = np.ones(len(order), bool)
    leading[1:] = group[order][1:] != group[order][:-1]
    chosen[order[leading]] = True
    return chosen

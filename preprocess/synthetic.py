"""
The embedded default data set: a deterministic synthetic icosahedral capsid of about one
million atoms, for demos and tests that must run offline; and a crowd of such capsids, each
atom of each moved at random, as a non-repetitive structure of any size.

One asymmetric unit of three protein-like chains (random-walk Cα traces, 3.8 Å steps, confined
to a flat ellipsoid tangent to a 200 Å sphere, with backbone and side-chain atoms around each
Cα) is copied by the 60 rotations of the icosahedral group, as a virus capsid is.
"""

import numpy as np

from .elements import vdw_radii
from .structure import Atoms

__all__ = ["DESCRIPTION", "CROWD_SPACING", "icosahedral_rotations", "synthetic_capsid",
           "crowd_description", "synthetic_crowd"]

DESCRIPTION = ("synthetic icosahedral capsid: 60 copies of a 3-chain asymmetric unit on a "
               "200 Å sphere (deterministic, seed 2020)")
#: Distance between the centres of neighbouring capsids of a crowd, Å (a capsid reaches
#: about 250 Å from its centre).
CROWD_SPACING = 560.0

_SYMBOLS = ("C", "N", "O", "S")
_SIDE_CHAIN_ELEMENTS = np.array([0, 0, 0, 0, 1, 2, 0, 2, 1, 3])  # ~ C 63 %, N 17 %, O 19 %, S 1 %


def icosahedral_rotations():
    """
    The 60 proper rotations of the icosahedral group.

    Returns
    -------
    ndarray, dtype=float64, shape=(60, 3, 3)
    """
    phi = (1 + 5**0.5) / 2
    generators = [_axis_rotation(np.array([0.0, 1.0, phi]), 2 * np.pi / 5),
                  _axis_rotation(np.array([1.0, 1.0, 1.0]), 2 * np.pi / 3)]
    group = {_key(np.eye(3)): np.eye(3)}
    frontier = [np.eye(3)]
    while frontier:
        grown = []
        for rotation in frontier:
            for generator in generators:
                product = generator @ rotation
                if _key(product) not in group:
                    group[_key(product)] = product
                    grown.append(product)
        frontier = grown
    return np.array([group[k] for k in sorted(group)])


def _unit_chain(rng, residues_per_chain, frame, centre):
    """
    One chain of the asymmetric unit: a confined random walk of Cα positions, each with the
    backbone N, CA, C, O and 0–7 side-chain atoms around it.

    Returns
    -------
    position : ndarray, shape=(k, 3), Å
    element : ndarray, dtype=int, shape=(k,)
        Indices into the element symbols.
    residue : ndarray, dtype=int, shape=(k,)
    """
    start = rng.normal(scale=10.0, size=3) * [1.0, 1.0, 0.4]
    trace = _confined_walk(rng, start, residues_per_chain, semi_axes=(50.0, 50.0, 18.0))
    side_counts = rng.integers(0, 8, residues_per_chain)
    per_residue = 4 + side_counts
    residue = np.repeat(np.arange(1, residues_per_chain + 1), per_residue)
    offset = rng.normal(scale=1.6, size=(per_residue.sum(), 3))
    is_first = np.zeros(per_residue.sum(), bool)
    is_first[np.cumsum(per_residue) - per_residue] = True
    offset[is_first] = 0.0  # the Cα itself
    element = _SIDE_CHAIN_ELEMENTS[rng.integers(0, len(_SIDE_CHAIN_ELEMENTS), len(offset))]
    backbone = (np.arange(len(offset)) - np.repeat(np.cumsum(per_residue) - per_residue,
                                                   per_residue)) < 4
    element[backbone] = np.tile([1, 0, 0, 2], residues_per_chain)[: backbone.sum()]
    local = np.repeat(trace, per_residue, axis=0) + offset
    return local @ frame + centre, element, residue


def synthetic_capsid(residues_per_chain=700, seed=2020):
    """
    Build the synthetic capsid.

    Parameters
    ----------
    residues_per_chain : int
        Residues in each of the three chains of the asymmetric unit (≈ 7.5 atoms each).
    seed : int

    Returns
    -------
    Atoms
        About ``60 * 3 * 7.5 * residues_per_chain`` atoms (943,680 for the default).
    """
    rng = np.random.default_rng(seed)
    centre_direction = np.array([0.31, 0.17, 0.94])
    centre_direction /= np.linalg.norm(centre_direction)
    tangent_u = np.cross(centre_direction, [0.0, 0.0, 1.0])
    tangent_u /= np.linalg.norm(tangent_u)
    tangent_v = np.cross(centre_direction, tangent_u)
    frame = np.stack([tangent_u, tangent_v, centre_direction])  # rows: local axes
    chains = [_unit_chain(rng, residues_per_chain, frame, 200.0 * centre_direction)
              for _ in range(3)]
    unit_position = np.concatenate([position for position, _, _ in chains])
    unit_element = np.concatenate([element for _, element, _ in chains])
    unit_residue = np.concatenate([residue for _, _, residue in chains])
    unit_chain = np.repeat(np.arange(3), [len(position) for position, _, _ in chains])

    rotations = icosahedral_rotations()
    copies = len(rotations)
    position = np.einsum("kij,mj->kmi", rotations, unit_position).reshape(-1, 3)
    radius_by_element, _ = vdw_radii(_SYMBOLS)
    element = np.tile(unit_element, copies).astype(np.uint8)
    chain = (np.arange(copies)[:, None] * 3 + unit_chain[None]).reshape(-1).astype(np.uint32)
    chain_names = tuple(f"{'ABC'[c]}_{k + 1}" for k in range(copies) for c in range(3))
    return Atoms(
        position=position.astype(np.float32),
        radius=radius_by_element[element],
        element=element,
        chain=chain,
        residue=np.tile(unit_residue, copies).astype(np.int32),
        element_symbols=_SYMBOLS,
        chain_names=chain_names,
    )


def crowd_description(capsids, jitter=0.5):
    """What :func:`synthetic_crowd` makes, in words (a file's ``source.description``)."""
    return (f"synthetic crowd: {capsids} capsids of 60 copies of a 3-chain unit, each turned "
            f"at random and each atom moved by a Gaussian of {jitter:g} Å (deterministic, "
            "seed 2020)")


def synthetic_crowd(capsids, residues_per_chain=700, seed=2020, jitter=0.5):
    """
    A crowd of `capsids` synthetic capsids (:func:`synthetic_capsid`) on a cubic lattice
    :data:`CROWD_SPACING` Å apart, each turned by a random rotation and each of its atoms
    moved by a Gaussian of `jitter` Å, so that no two capsids, nor two units of one, are
    alike: a non-repetitive structure of about ``capsids * 943,680`` atoms, made one capsid
    at a time, so that a crowd larger than memory can be built out of core.

    Yields
    ------
    Atoms
        One capsid, its chains named ``<chain>.<capsid>`` (``A_1.1``: chain A of unit 1 of
        capsid 1); capsid k is the same whatever the number of capsids.
    """
    unit = synthetic_capsid(residues_per_chain, seed)
    side = max(1, int(np.ceil(capsids ** (1 / 3) - 1e-9)))
    for k in range(capsids):
        rng = np.random.default_rng([seed, k])
        q, r = np.linalg.qr(rng.normal(size=(3, 3)))
        rotation = q * np.sign(np.diag(r))
        if np.linalg.det(rotation) < 0:
            rotation[:, 0] = -rotation[:, 0]
        site = np.array(np.unravel_index(k, (side,) * 3), np.float64) * CROWD_SPACING
        position = unit.position @ rotation.T + site
        position += rng.normal(scale=jitter, size=position.shape)
        yield Atoms(position=position.astype(np.float32), radius=unit.radius,
                    element=unit.element, chain=unit.chain, residue=unit.residue,
                    element_symbols=unit.element_symbols,
                    chain_names=tuple(f"{name}.{k + 1}" for name in unit.chain_names))


def _confined_walk(rng, start, steps, semi_axes):
    """Cα positions of a 3.8 Å random walk kept inside an ellipsoid; shape (steps, 3)."""
    semi_axes = np.asarray(semi_axes)
    directions = rng.normal(size=(steps, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    trace = np.empty((steps, 3))
    here = np.asarray(start, dtype=np.float64)
    for i in range(steps):  # per residue, ~2,100 per asymmetric unit
        step = 3.8 * directions[i]
        if np.sum(((here + step) / semi_axes) ** 2) > 1.0:
            step = -step  # turn back into the ellipsoid
        here = here + step
        trace[i] = here
    return trace


def _axis_rotation(axis, angle):
    axis = axis / np.linalg.norm(axis)
    x, y, z = axis
    cross = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross


def _key(rotation):
    return tuple(np.round(rotation, 6).ravel().tolist())

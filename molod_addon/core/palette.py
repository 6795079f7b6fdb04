"""
Colour schemes, as packed RGBA8 words (red in the lowest byte; alpha 0 marks a hidden point).

* Elements: the CPK colours as Jmol publishes them.
* Chains and entities: a fixed list of 12 well-separated hues, repeating.
* Residues: amino acids by property, RasMol's ``amino`` scheme (RasMol 2.6 reference manual,
  "Amino Colours"); nucleotides by RasMol's ``shapely`` nucleotide colours (U and I as Jmol
  adds them); every other residue (ligands, water, unknown) grey.
* B-factors: blue, white, red (ColorBrewer's RdBu end and middle colours, Brewer 2003,
  colorbrewer2.org), interpolated in sRGB between two B-factors (the data set's 5th and 95th
  percentiles) and held at the ends beyond them.

Coarse points (clusters) take one colour from their atoms': the most frequent
(:func:`majority_colours`) or the mean in linear light (:func:`mean_colours`).
"""

import numpy as np

__all__ = ["element_colours", "chain_colours", "entity_colours", "residue_colours",
           "bfactor_colours", "pack_rgba8", "unpack_srgb8", "mean_colours",
           "majority_colours", "copy_tint", "BFACTOR_RGB", "OTHER_RESIDUE_RGB", "COPY_TINTS"]

# Jmol CPK colours (sRGB, 0-255) of the elements most common in biomolecules.
_ELEMENT_RGB = {
    "H": (255, 255, 255), "C": (144, 144, 144), "N": (48, 80, 248), "O": (255, 13, 13),
    "S": (255, 255, 48), "P": (255, 128, 0), "Se": (255, 161, 0), "Fe": (224, 102, 51),
    "Mg": (138, 255, 0), "Ca": (61, 255, 0), "Zn": (125, 128, 176), "Na": (171, 92, 242),
    "K": (143, 64, 212), "Cl": (31, 240, 31), "Mn": (156, 122, 199), "Cu": (200, 128, 51),
    "F": (144, 224, 80), "Br": (166, 41, 41), "I": (148, 0, 148),
}
_OTHER_RGB = (255, 20, 147)
_CHAIN_RGB = np.array([
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
    (174, 199, 232), (255, 187, 120)])

# RasMol "amino" colours (sRGB), by amino acid property.
_AMINO_RGB = {
    ("ASP", "GLU"): (230, 10, 10), ("CYS", "MET", "MSE"): (230, 230, 0),
    ("LYS", "ARG"): (20, 90, 255), ("SER", "THR"): (250, 150, 0),
    ("PHE", "TYR"): (50, 50, 170), ("ASN", "GLN"): (0, 220, 220), ("GLY",): (235, 235, 235),
    ("LEU", "VAL", "ILE"): (15, 130, 15), ("ALA",): (200, 200, 200),
    ("TRP",): (180, 90, 180), ("HIS",): (130, 130, 210), ("PRO",): (220, 150, 130),
}
# RasMol "shapely" nucleotide colours; U and I as Jmol adds them. RNA names, DNA's "D" ones.
_NUCLEOTIDE_RGB = {"A": (160, 160, 255), "C": (255, 140, 75), "G": (255, 112, 112),
                   "T": (160, 255, 160), "U": (255, 128, 128), "I": (128, 255, 255)}
_RESIDUE_RGB = {name: rgb for names, rgb in _AMINO_RGB.items() for name in names}
_RESIDUE_RGB.update({prefix + base: rgb for base, rgb in _NUCLEOTIDE_RGB.items()
                     for prefix in ("", "D")})
#: Residues neither amino acid nor nucleotide: ligands, ions, water.
OTHER_RESIDUE_RGB = (128, 128, 128)
#: Low, middle and high B-factor colours (sRGB).
BFACTOR_RGB = np.array([(33, 102, 172), (247, 247, 247), (178, 24, 43)], np.float64)


#: The shades copies of a data set take (linear-light factors on the scheme's colours), by
#: their place in a lattice of cells the data set's size: the parity of each axis' cell picks
#: one of 8, so that the copies on either side of one along every axis differ. Each but the
#: first (the source's cell, unchanged) is the white of no change half-way towards a hue, and
#: darker by up to a third: copies differ in hue and in lightness (two 1f2n capsids side by
#: side by ΔE*ab > 10, tests/render/test_first_picture.py).
COPY_TINTS = np.array([(1.0, 1.0, 1.0), (0.62, 0.78, 1.0), (1.0, 0.78, 0.55),
                       (0.72, 0.95, 0.66), (0.95, 0.62, 0.62), (0.82, 0.72, 1.0),
                       (0.66, 0.93, 0.95), (1.0, 0.9, 0.6)]) * np.array(
    [1.0, 0.8, 0.9, 0.7, 0.85, 0.75, 0.95, 0.68])[:, None]


def copy_tint(model_matrix, low, high):
    """
    The shade of one copy of a data set (:data:`COPY_TINTS`): by the cell its origin lies in
    (in its own axes, cells of its atoms' size, so that a ``--grid`` lattice's neighbours
    differ), the same on every machine and in every frame while it stays in its cell.

    Parameters
    ----------
    model_matrix : array_like, shape=(4, 4)
        The copy's object space (Å) to world.
    low, high : array_like, shape=(3,)
        The data set's atom bounds (Å).

    Returns
    -------
    tuple of 3 float
        Linear-light factors on its colours.

    Examples
    --------
    >>> m = np.eye(4); m[0, 3] = 100.0
    >>> copy_tint(np.eye(4), [0, 0, 0], [100, 100, 100]) != copy_tint(m, [0, 0, 0], [100] * 3)
    True
    """
    model = np.asarray(model_matrix, np.float64)
    origin = np.linalg.solve(model[:3, :3], model[:3, 3])  # the origin in its own axes, Å
    size = np.maximum(np.asarray(high, np.float64) - np.asarray(low, np.float64), 1e-6)
    cell = np.rint(origin / size).astype(np.int64) % 2
    return tuple(float(c) for c in COPY_TINTS[int(cell[0] + 2 * cell[1] + 4 * cell[2])])


def pack_rgba8(rgb):
    """sRGB colours (..., 3) in 0-255 -> linear-light packed RGBA8 words (uint32, ...), alpha 255.

    The renderer works in linear light, so colours are converted from sRGB here, once."""
    srgb = np.asarray(rgb, dtype=np.float64) / 255
    linear = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)
    byte = np.rint(linear * 255).astype(np.uint32)
    return byte[..., 0] | (byte[..., 1] << 8) | (byte[..., 2] << 16) | np.uint32(255 << 24)


def unpack_srgb8(words):
    """Packed words (uint32, ...) -> sRGB colours (..., 3) in 0-255 (float64), the inverse of
    :func:`pack_rgba8` up to its rounding."""
    words = np.asarray(words, np.uint32)
    linear = np.stack([(words >> shift) & 0xFF for shift in (0, 8, 16)], -1) / 255
    srgb = np.where(linear <= 0.0031308, linear * 12.92, 1.055 * linear ** (1 / 2.4) - 0.055)
    return srgb * 255


def element_colours(symbols):
    """Packed colour of each element symbol of a ``.lod`` file's table; uint32, (len(symbols),)."""
    return pack_rgba8([_ELEMENT_RGB.get(s, _OTHER_RGB) for s in symbols])


_CHAIN_PACKED = pack_rgba8(_CHAIN_RGB)


def chain_colours(chain):
    """Packed colour of each chain index; uint32, same shape as `chain`."""
    return _CHAIN_PACKED[np.asarray(chain) % len(_CHAIN_PACKED)]


def entity_colours(entity):
    """Packed colour of each entity index (the chains' hues, from the third on, so that the
    first entities do not look like the first chains); uint32, same shape as `entity`."""
    return _CHAIN_PACKED[(np.asarray(entity) + 2) % len(_CHAIN_PACKED)]


def residue_colours(names):
    """Packed colour of each residue name of a ``.lod`` file's table (upper case, as the
    PDB writes them); uint32, (len(names),)."""
    return pack_rgba8(np.array([_RESIDUE_RGB.get(str(name).upper(), OTHER_RESIDUE_RGB)
                                for name in names], np.float64).reshape(-1, 3))


def bfactor_colours(b_factor, low, high):
    """
    Packed colour of B-factors on the blue-white-red scale.

    Parameters
    ----------
    b_factor : ndarray, dtype=float, shape=(n,)
        Å².
    low, high : float
        The B-factors drawn blue and red (Å²); white halfway. Equal ones draw everything white.

    Returns
    -------
    ndarray, dtype=uint32, shape=(n,)
    """
    b_factor = np.asarray(b_factor, np.float64)
    if high > low:
        t = np.clip((b_factor - low) / (high - low), 0.0, 1.0)
    else:
        t = np.full(b_factor.shape, 0.5)
    rgb = np.stack([np.interp(t, (0.0, 0.5, 1.0), BFACTOR_RGB[:, c]) for c in range(3)], -1)
    return pack_rgba8(rgb)


def _channels(colours):
    return np.stack([(colours >> shift) & 0xFF for shift in (0, 8, 16, 24)], 1)


def mean_colours(colours, group, n_groups=None, weight=None):
    """
    Mean of packed colours per group (in linear light, as the words hold it).

    Parameters
    ----------
    colours : ndarray, dtype=uint32, shape=(n,)
    group : ndarray, dtype=int, shape=(n,)
        0 .. `n_groups` - 1.
    n_groups : int, optional
        Groups (default: one more than the largest); a group without colours gets 0.
    weight : ndarray, dtype=float, shape=(n,), optional
        How much each colour counts (> 0); equally without it.

    Returns
    -------
    ndarray, dtype=uint32, shape=(n_groups,)
    """
    group = np.asarray(group, np.int64)
    n_groups = int(group.max()) + 1 if n_groups is None else int(n_groups)
    channels = _channels(np.asarray(colours, np.uint32))
    if weight is None:
        weight = np.ones(len(group))
    total = np.bincount(group, weight, minlength=n_groups)
    mean = np.stack([np.bincount(group, channels[:, c] * weight, minlength=n_groups)
                     for c in range(4)], 1) / np.where(total > 0, total, 1)[:, None]
    byte = np.rint(mean).astype(np.uint32)
    return byte[:, 0] | (byte[:, 1] << 8) | (byte[:, 2] << 16) | (byte[:, 3] << 24)


def majority_colours(colours, group, n_groups, preferred=None):
    """
    The most frequent colour per group, without a Python loop over groups.

    Parameters
    ----------
    colours : ndarray, dtype=uint32, shape=(n,)
    group : ndarray, dtype=int, shape=(n,)
        0 .. `n_groups` - 1.
    n_groups : int
    preferred : ndarray, dtype=uint32, shape=(n_groups,), optional
        Where colours tie for most frequent, the group takes this one if it is among them
        (the representative atom's); otherwise, and without it, the tie goes to the
        smallest word.

    Returns
    -------
    ndarray, dtype=uint32, shape=(n_groups,)
        0 for a group without colours.
    """
    colours = np.asarray(colours, np.uint32)
    group = np.asarray(group, np.int64)
    result = np.zeros(int(n_groups), np.uint32)
    if len(colours) == 0:
        return result
    values, value_id = np.unique(colours, return_inverse=True)
    kinds = len(values)
    pairs, counts = np.unique(group * kinds + value_id.ravel(), return_counts=True)
    pair_group, pair_value = pairs // kinds, pairs % kinds
    score = 2 * counts
    if preferred is not None:
        score = score + (values[pair_value] == np.asarray(preferred, np.uint32)[pair_group])
    # per group, the pair of highest score (the smallest value among equals: a stable sort)
    order = np.lexsort((-score, pair_group))
    first = order[np.flatnonzero(np.diff(pair_group[order], prepend=-1))]
    result[pair_group[first]] = values[pair_value[first]]
    return result

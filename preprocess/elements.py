"""
Van der Waals radii by element and the element codes stored in ``.lod`` files.

Radii (Å) are Bondi's [1]_; elements he does not list take the values of Mantina et al. [2]_,
which extend Bondi's set consistently over the main groups. Elements in neither table (most
transition metals) are drawn at :data:`DEFAULT_RADIUS`.

.. [1] A. Bondi, "van der Waals Volumes and Radii", J. Phys. Chem. 68, 441-451 (1964).
.. [2] M. Mantina, A. C. Chamberlin, R. Valero, C. J. Cramer, D. G. Truhlar, "Consistent van der
   Waals Radii for the Whole Main Group", J. Phys. Chem. A 113, 5806-5812 (2009).
"""

import numpy as np

__all__ = ["VDW_RADIUS", "DEFAULT_RADIUS", "canonical_symbols", "vdw_radii"]

# Element symbol -> van der Waals radius in Å.
VDW_RADIUS = {
    # Bondi (1964)
    "H": 1.20, "He": 1.40, "Li": 1.82, "C": 1.70, "N": 1.55, "O": 1.52, "F": 1.47,
    "Ne": 1.54, "Na": 2.27, "Mg": 1.73, "Si": 2.10, "P": 1.80, "S": 1.80, "Cl": 1.75,
    "Ar": 1.88, "K": 2.75, "Ni": 1.63, "Cu": 1.40, "Zn": 1.39, "Ga": 1.87, "As": 1.85,
    "Se": 1.90, "Br": 1.85, "Kr": 2.02, "Pd": 1.63, "Ag": 1.72, "Cd": 1.58, "In": 1.93,
    "Sn": 2.17, "Te": 2.06, "I": 1.98, "Xe": 2.16, "Pt": 1.72, "Au": 1.66, "Hg": 1.55,
    "Tl": 1.96, "Pb": 2.02, "U": 1.86,
    # Mantina et al. (2009), for main-group elements Bondi does not list
    "Be": 1.53, "B": 1.92, "Al": 1.84, "Ca": 2.31, "Ge": 2.11, "Rb": 3.03, "Sr": 2.49,
    "Sb": 2.06, "Cs": 3.43, "Ba": 2.68, "Bi": 2.07, "Po": 1.97, "At": 2.02, "Rn": 2.20,
    "Fr": 3.48, "Ra": 2.83,
}

#: Radius in Å for elements without a tabulated value (and for unknown elements, "X").
DEFAULT_RADIUS = 2.0


def canonical_symbols(symbols):
    """
    Write element symbols as the periodic table does ("FE" -> "Fe"); blanks become "X".

    Parameters
    ----------
    symbols : ndarray, dtype=str, shape=(k,)

    Returns
    -------
    ndarray, dtype=str, shape=(k,)
    """
    cleaned = np.char.capitalize(np.char.strip(np.asarray(symbols, dtype=str)))
    return np.where(cleaned == "", "X", cleaned)


def vdw_radii(symbols):
    """
    Van der Waals radius of each canonical element symbol.

    Parameters
    ----------
    symbols : sequence of str, length k

    Returns
    -------
    radius : ndarray, dtype=float32, shape=(k,), Å
    untabulated : list of str
        The symbols that took :data:`DEFAULT_RADIUS`.
    """
    radius = np.array([VDW_RADIUS.get(s, DEFAULT_RADIUS) for s in symbols], dtype=np.float32)
    untabulated = [s for s in symbols if s not in VDW_RADIUS]
    return radius, untabulated

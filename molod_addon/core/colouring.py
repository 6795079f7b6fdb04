"""
How a data set is coloured: its scheme, the rule that gives a coarse point (a cluster of
atoms) one colour, and per chain group whether it is shown and in which colour of the user's.

A chain group is a chain of the deposited model: an assembly names each copy of chain ``A``
``A_<operator>`` (``A_1x61``), and its copies are shown, hidden and recoloured together, so
that the list stays short (1M4X assembly 1: 5,040 chains in 3 groups).

Pure Python and numpy: no ``bpy``, no ``gpu``.
"""

from dataclasses import dataclass, field

import numpy as np

__all__ = ["SCHEMES", "SCHEME_NEEDS", "COARSE_RULES", "DEFAULT_COARSE", "ChainStyle",
           "Colouring", "chain_groups", "coarse_meaning"]

#: The colour schemes, in the order the UI offers them.
SCHEMES = ("ELEMENT", "CHAIN", "RESIDUE", "ENTITY", "BFACTOR", "INGREDIENT")
#: The optional ``.lod`` field each scheme needs (:data:`preprocess.lodfile.OPTIONAL_ATOM_FIELDS`)
#: and what it is called; files built before those fields offer only Element and Chain.
SCHEME_NEEDS = {"RESIDUE": ("residue_name", "residue names"),
                "ENTITY": ("entity", "entities"), "BFACTOR": ("b_factor", "B-factors")}
#: How a coarse point gets one colour from its atoms: the colour most of them have, or their
#: mean colour (in linear light). B-factors are always averaged, then coloured.
COARSE_RULES = ("MAJORITY", "MEAN")
#: The default rule: the mean. ``make bench-colour`` measured both against level 0 on 1sva
#: assembly 1 (docs/benchmarks.md): level 0's red, blue and grey atoms themselves average to
#: pink on screen, and the mean stays closer to that colour at every level and for every
#: scheme measured (element, chain, residue), while the majority turns the capsid grey by
#: element (the carbon most clusters are made of) and green by residue at level 4 (leucine,
#: valine and isoleucine share one colour). The majority is there to read off what most of
#: a cluster is.
DEFAULT_COARSE = "MEAN"


def coarse_meaning(scheme, coarse):
    """What the colour of a coarse point means, in a few words for the UI."""
    if scheme == "BFACTOR":
        return "the mean B-factor of its atoms"
    what = {"ELEMENT": "element", "CHAIN": "chain", "RESIDUE": "residue type",
            "ENTITY": "molecule", "INGREDIENT": "ingredient"}.get(scheme, "colour")
    if coarse == "MEAN":
        return f"the mean {what} colour of its atoms"
    return f"the {what} most of its atoms have"


@dataclass(frozen=True)
class ChainStyle:
    """
    Chain groups hidden and chain groups in a colour of the user's. Hashable: it is part of
    the key that says which GPU pages may be shared (:attr:`.frame.DrawItem.residency_key`).

    Attributes
    ----------
    hidden : frozenset of str
        Names of chain groups not drawn.
    colours : tuple of (str, (int, int, int))
        Chain group name and its sRGB colour (0-255), sorted by name; it replaces the
        scheme's colour of the group's atoms, whatever the scheme.
    """

    hidden: frozenset = frozenset()
    colours: tuple = ()

    @classmethod
    def of(cls, hidden=(), colours=None):
        """From any iterable of hidden names and a dict name -> sRGB (0..1 floats)."""
        bytes_of = {name: tuple(int(round(min(max(float(c), 0.0), 1.0) * 255)) for c in rgb)
                    for name, rgb in (colours or {}).items()}
        return cls(frozenset(hidden), tuple(sorted(bytes_of.items())))

    def __bool__(self):
        return bool(self.hidden or self.colours)

    def differs(self, other):
        """Names of the chain groups whose style differs between `self` and `other`."""
        mine, theirs = dict(self.colours), dict(other.colours)
        return (set(self.hidden) ^ set(other.hidden)) | {
            name for name in mine.keys() | theirs.keys() if mine.get(name) != theirs.get(name)}


@dataclass(frozen=True)
class Colouring:
    """
    Attributes
    ----------
    scheme : str
        One of :data:`SCHEMES`.
    coarse : str
        One of :data:`COARSE_RULES`.
    chains : ChainStyle
    """

    scheme: str = "ELEMENT"
    coarse: str = DEFAULT_COARSE
    chains: ChainStyle = field(default_factory=ChainStyle)

    def __post_init__(self):
        if self.scheme not in SCHEMES:
            raise ValueError(f"unknown colour scheme '{self.scheme}' (choose from "
                             f"{', '.join(SCHEMES)})")
        if self.coarse not in COARSE_RULES:
            raise ValueError(f"unknown coarse colour rule '{self.coarse}' (choose from "
                             f"{', '.join(COARSE_RULES)})")


def chain_groups(chain_names, assembly, ensemble=False):
    """
    The chain groups of a ``.lod``'s chains.

    Parameters
    ----------
    chain_names : sequence of str
        The file's ``chain_names``.
    assembly : str or None
        The file's ``assembly``: its chains are named ``<chain>_<operator>``; without one,
        each chain is a group of its own (a deposited chain id may hold a ``_``).
    ensemble : bool, optional
        The file is an ensemble of ingredients, whose chains are named
        ``<ingredient>/<chain>_<operator>``: a group is an ingredient, all its chains.

    Returns
    -------
    names : tuple of str
        The groups, in the order of their first chain.
    group : ndarray, dtype=int64, shape=(n_chains,)
        Each chain's group.
    copies : ndarray, dtype=int64, shape=(n_groups,)
        Chains in each group.
    """
    names = [str(name) for name in chain_names]
    if ensemble:
        names = [name.split("/", 1)[0] for name in names]
    elif assembly is not None:
        names = [name.rsplit("_", 1)[0] if "_" in name else name for name in names]
    unique, first, group = np.unique(np.array(names, dtype=object) if names else
                                     np.zeros(0, object), return_index=True,
                                     return_inverse=True)
    order = np.argsort(first, kind="stable")  # groups in the order of their first chain
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    group = rank[np.asarray(group, np.int64).ravel()]
    return (tuple(str(unique[index]) for index in order), group,
            np.bincount(group, minlength=len(order)).astype(np.int64))

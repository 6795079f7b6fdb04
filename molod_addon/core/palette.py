"""
Colour schemes, as packed RGBA8 words (red in the lowest byte).

Element colours are the CPK colours as Jmol publishes them; chains take colours from a fixed
list of 12 well-separated hues, repeating.
"""

import numpy as np

__all__ = ["element_colours", "chain_colours", "pack_rgba8", "mean_colours"]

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


def pack_rgba8(rgb):
    """sRGB colours (..., 3) in 0-255 -> linear-light packed RGBA8 words (uint32, ...), alpha 255.

    The renderer works in linear light, so colours are converted from sRGB here, once."""
    srgb = np.asarray(rgb, dtype=np.float64) / 255
    linear = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)
    byte = np.rint(linear * 255).astype(np.uint32)
    return byte[..., 0] | (byte[..., 1] << 8) | (byte[..., 2] << 16) | np.uint32(255 << 24)


def element_colours(symbols):
    """Packed colour of each element symbol of a ``.lod`` file's table; uint32, (len(symbols),)."""
    return pack_rgba8([_ELEMENT_RGB.get(s, _OTHER_RGB) for s in symbols])


_CHAIN_PACKED = pack_rgba8(_CHAIN_RGB)


def chain_colours(chain):
    """Packed colour of each chain index; uint32, same shape as `chain`."""
    return _CHAIN_PACKED[np.asarray(chain) % len(_CHAIN_PACKED)]


def mean_colours(colours, group):
    """Mean of packed colours (uint32, (n,)) per group 0..k-1; packed uint32, (k,)."""
    channels = np.stack([(colours >> shift) & 0xFF for shift in (0, 8, 16, 24)], 1)
    count = np.bincount(group)
    mean = np.stack([np.bincount(group, channels[:, c]) for c in range(4)], 1) / count[:, None]
    byte = np.rint(mean).astype(np.uint32)
    return byte[:, 0] | (byte[:, 1] << 8) | (byte[:, 2] << 16) | (byte[:, 3] << 24)

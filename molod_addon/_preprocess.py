"""
The one place the Blender layer imports :mod:`preprocess` from.

Inside the installed extension both packages are subpackages of the extension
(``bl_ext.<repository>.molod.preprocess``); when ``molod_addon`` is used from a checkout (tests,
scripts, ``python -m molod_addon``) they are top-level packages side by side.
"""

if __package__.count(".") >= 1:
    from ..preprocess.errors import InputError, LodFormatError
    from ..preprocess.lodfile import LodFile
    from ..preprocess.pointcode import RADIUS_MAX, RADIUS_MIN
else:
    from preprocess.errors import InputError, LodFormatError
    from preprocess.lodfile import LodFile
    from preprocess.pointcode import RADIUS_MAX, RADIUS_MIN

__all__ = ["InputError", "LodFile", "LodFormatError", "RADIUS_MAX", "RADIUS_MIN"]

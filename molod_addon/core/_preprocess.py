"""
The one place the Blender layer imports :mod:`preprocess` from.

Inside the installed extension both packages are subpackages of the extension
(``bl_ext.<repository>.molod.preprocess``, this module
``bl_ext.<repository>.molod.molod_addon.core._preprocess``); when ``molod_addon`` is used from
a checkout (tests, scripts, ``python -m molod_addon``) they are top-level packages side by
side. Nothing here reads structure files: that needs biotite, whose import takes a second,
and the add-on does it in child processes (:mod:`.import_job`, :mod:`.assembly_listing`).
"""

if __package__.count(".") >= 2:  # molod_addon.core inside a package
    from ... import preprocess as _package
    from ...preprocess.build import out_of_core_refusal
    from ...preprocess.errors import InputError, LodFormatError
    from ...preprocess.formats import FORMATS
    from ...preprocess.instancing import as_matrices, rotation_deviation, transformed_boxes
    from ...preprocess.lodcheck import ROTATION_TOLERANCE
    from ...preprocess.lodfile import VERSION_INSTANCED, LodFile
    from ...preprocess.lodparts import file_sha256
    from ...preprocess.memory import parse_memory_limit
    from ...preprocess.names import file_name_part, structure_stem
    from ...preprocess.pointcode import RADIUS_MAX, RADIUS_MIN, pack_points, unpack_points
else:
    import preprocess as _package
    from preprocess.build import out_of_core_refusal
    from preprocess.errors import InputError, LodFormatError
    from preprocess.formats import FORMATS
    from preprocess.instancing import as_matrices, rotation_deviation, transformed_boxes
    from preprocess.lodcheck import ROTATION_TOLERANCE
    from preprocess.lodfile import VERSION_INSTANCED, LodFile
    from preprocess.lodparts import file_sha256
    from preprocess.memory import parse_memory_limit
    from preprocess.names import file_name_part, structure_stem
    from preprocess.pointcode import RADIUS_MAX, RADIUS_MIN, pack_points, unpack_points

#: Version of the preprocessing code (part of the import cache's key).
PREPROCESS_VERSION = _package.__version__

__all__ = ["FORMATS", "InputError", "LodFile", "LodFormatError", "RADIUS_MAX", "RADIUS_MIN",
           "ROTATION_TOLERANCE", "VERSION_INSTANCED", "as_matrices", "file_sha256",
           "rotation_deviation", "transformed_boxes", "file_name_part", "out_of_core_refusal",
           "parse_memory_limit", "structure_stem", "pack_points", "unpack_points",
           "PREPROCESS_VERSION"]


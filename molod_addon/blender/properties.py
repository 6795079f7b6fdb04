"""Settings stored with each data set object (an Empty) and with the scene in the .blend: the
render settings are Blender properties made from :data:`core.settings.SETTINGS`."""

import bpy

from ..core.import_job import BuildParameters
from ..core.lod import LodSettings
from ..core.settings import held_by

__all__ = ["MolodChainGroup", "MolodBuildSource", "MolodDatasetSettings", "MolodSceneSettings",
           "CLASSES"]


def _redraw_3d_views(self, context):
    """A data set's setting changed: its 3D views draw it anew (Blender redraws them only
    for its own properties)."""
    screen = getattr(context, "screen", None)
    for area in screen.areas if screen else ():
        if area.type == "VIEW_3D":
            area.tag_redraw()


def _lod_path_changed(self, context):
    """A data set's file changed: list its chain groups anew (keeping the settings of those
    it still has), and redraw."""
    from . import colour_panel  # (it imports the scene, which needs these classes)

    colour_panel.sync_chain_groups(self)
    _redraw_3d_views(self, context)


class MolodChainGroup(bpy.types.PropertyGroup):
    """One chain of the deposited model and its copies in the assembly (``name`` is its
    chain id): shown or hidden, in the scheme's colour or the user's."""

    copies: bpy.props.IntProperty(name="Copies", min=0, default=1,
                                  description="Chains of the data set in this group")
    show: bpy.props.BoolProperty(
        name="Show", default=True, update=_redraw_3d_views,
        description="Draw this chain and its copies (spheres, surface and Realize)")
    use_colour: bpy.props.BoolProperty(
        name="Own colour", default=False, update=_redraw_3d_views,
        description="Draw this chain and its copies in the colour beside, whatever the "
                    "colour scheme")
    colour: bpy.props.FloatVectorProperty(
        name="Colour", subtype="COLOR_GAMMA", size=3, min=0.0, max=1.0,
        default=(0.8, 0.8, 0.8), update=_redraw_3d_views,
        description="The chain's colour when Own colour is on")


def _blend_relative_path_options():
    """Blender 5.0 asks file path properties to declare that they take "//" paths; 4.2 to 4.5
    do not know the option (and a property made outside a class would not say so)."""
    if "is_path_supports_blend_relative" in bpy.types.Property.bl_rna.properties:
        return {"PATH_SUPPORTS_BLEND_RELATIVE"}
    return set()


class MolodBuildSource(bpy.types.PropertyGroup):
    """What a data set's ``.lod`` was built from, kept so that Rebuild can make the file
    again where it is missing: the structure file (or the PDB entry it was fetched as), its
    SHA-256 and the build's parameters (those of :class:`core.import_job.BuildParameters`).
    Set at import, and by Open .lod from the file's metadata; empty for a .blend saved
    before they were kept and for a file not built from a structure file."""

    path: bpy.props.StringProperty(
        name="Structure file", subtype="FILE_PATH", options=_blend_relative_path_options(),
        description="The structure file the .lod was built from (relative to the .blend "
                    "where it lies in its folder); Rebuild reads it again")
    sha256: bpy.props.StringProperty(
        name="SHA-256", description="Of the structure file's bytes when the .lod was built: "
                                    "Rebuild refuses a file that differs")
    pdb_id: bpy.props.StringProperty(
        name="PDB ID", description="The PDB entry the structure file was fetched as; "
                                   "Rebuild fetches it again where the file is missing")
    assembly: bpy.props.StringProperty(name="Assembly",
                                       description="Empty: the deposited model")
    model: bpy.props.IntProperty(name="Model", min=1, default=1)
    max_atoms_per_page: bpy.props.IntProperty(name="Atoms per page", min=1, max=32768,
                                              default=32768)
    method: bpy.props.StringProperty(name="Clustering", default="centroid")
    altloc: bpy.props.StringProperty(name="Alternate locations", default="first")
    instanced: bpy.props.BoolProperty(name="Copies as instances", default=True)

    @property
    def kept(self):
        """Whether anything to rebuild from is kept (a file, or a PDB entry to fetch)."""
        return bool(self.sha256 and (self.path or self.pdb_id))

    def parameters(self):
        """The :class:`core.import_job.BuildParameters` kept."""
        return BuildParameters(self.assembly, self.max_atoms_per_page, self.method,
                               self.altloc, self.instanced, self.model)

    def keep(self, path, sha256, parameters, pdb_id=""):
        """Keep what the data set was built from: the structure file at `path` (stored as
        given, ``//`` relative or absolute), its `sha256` and the build's `parameters`."""
        self.path, self.sha256, self.pdb_id = path, sha256, pdb_id
        self.assembly, self.model = parameters.assembly, parameters.model
        self.max_atoms_per_page, self.method = parameters.max_atoms_per_page, parameters.method
        self.altloc, self.instanced = parameters.altloc, parameters.instanced


_PROPERTY_OF_KIND = {"FLOAT": bpy.props.FloatProperty, "INT": bpy.props.IntProperty,
                     "BOOL": bpy.props.BoolProperty, "ENUM": bpy.props.EnumProperty}


def _property(setting):
    """The Blender property of a :class:`core.settings.Setting`; a change redraws the 3D
    views."""
    options = dict(name=setting.label, description=setting.description,
                   default=setting.default, update=_redraw_3d_views)
    if setting.minimum is not None:
        options["min"] = setting.minimum
    if setting.maximum is not None:
        options["max"] = setting.maximum
    if setting.items:
        options["items"] = list(setting.items)
    if setting.slider and (setting.minimum, setting.maximum) == (0.0, 1.0):
        # a fraction (not the render level: FACTOR shows as a percentage where users ask)
        options["subtype"] = "FACTOR"
    return _PROPERTY_OF_KIND[setting.kind](**options)


def _with_settings_of(holder):
    """A class decorator: the properties of `holder`'s settings (``"DATA_SET"`` or
    ``"SCENE"``) join the class's annotations, which Blender reads when it registers it."""
    def declare(cls):
        cls.__annotations__ = {**cls.__dict__.get("__annotations__", {}),
                               **{s.name: _property(s) for s in held_by(holder)}}
        return cls
    return declare


@_with_settings_of("DATA_SET")
class MolodDatasetSettings(bpy.types.PropertyGroup):
    """A data set's file and placement, what the file was built from, its chain groups and
    its render settings."""

    lod_path: bpy.props.StringProperty(
        name="LOD file", description="The .lod file this object draws", subtype="FILE_PATH",
        options=_blend_relative_path_options(), update=_lod_path_changed)
    origin_offset: bpy.props.FloatVectorProperty(
        name="Origin offset (Å)", size=3, default=(0.0, 0.0, 0.0), update=_redraw_3d_views,
        description="Added to the file's coordinates, so the object's origin sits at the "
                    "structure's centre")
    chain_groups: bpy.props.CollectionProperty(type=MolodChainGroup)
    chain_group_index: bpy.props.IntProperty(name="Active chain", default=0)
    source: bpy.props.PointerProperty(type=MolodBuildSource)

    def lod_settings(self):
        """The renderer's :class:`LodSettings` of these properties."""
        return LodSettings(
            mode=self.lod_mode, basic_level=self.basic_level, render_level=self.render_level,
            error_pixels=self.error_pixels, distance_threshold=self.distance_threshold,
            distance_tolerance=self.distance_tolerance, target_fps=self.target_fps,
            framerate_floor=self.framerate_floor)


@_with_settings_of("SCENE")
class MolodSceneSettings(bpy.types.PropertyGroup):
    """The scene's render settings: supersampling, depth of field and the effects."""


CLASSES = (MolodChainGroup, MolodBuildSource, MolodDatasetSettings, MolodSceneSettings)

"""Settings stored with each data set object (an Empty) in the .blend."""

import bpy

from ..core.colouring import DEFAULT_COARSE
from ..core.dof import MAX_COC_LIMIT
from ..core.effects import EDGE_MAX_WIDTH
from ..core.lod import LodSettings
from ..core.styles import DEFAULT_STYLE, STYLES
from ..core.surface import DEFAULT_SHARPNESS

__all__ = ["MolodChainGroup", "MolodDatasetSettings", "MolodSceneSettings", "CLASSES"]

_LOD_MODES = [
    ("AUTO", "Auto", "Per page, the coarsest level whose error stays within a pixel budget"),
    ("MANUAL", "Manual", "One render level for every page"),
    ("DISTANCE", "Distance", "Coarser beyond a distance from the camera, blended over a band"),
    ("FRAMERATE", "Frame rate", "Drops a level while the frame rate stays below a target"),
]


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


# Appended only: a .blend stores an enum by its items' positions.
_COLOUR_SCHEMES = [
    ("ELEMENT", "Element", "CPK colours by element (Jmol's)"),
    ("CHAIN", "Chain", "One colour per chain (12 hues, repeating)"),
    ("RESIDUE", "Residue", "Amino acids by property (RasMol's amino colours), nucleotides "
                           "each their own (RasMol's shapely ones), everything else grey"),
    ("ENTITY", "Molecule", "One colour per entity: each distinct polymer, each kind of "
                           "ligand, the water (PDBx entities, or a PDB file's COMPND "
                           "molecules)"),
    ("BFACTOR", "B-factor", "Blue (low) through white to red (high), between the data set's "
                            "5th and 95th percentile B-factor"),
]
_COARSE_RULES = [
    ("MAJORITY", "Majority", "A coarse point (a cluster of atoms, drawn above level 0) has "
                             "the colour most of its atoms have: by element mostly carbon "
                             "grey. Shows what most of each cluster is, not how the atoms "
                             "look from afar"),
    ("MEAN", "Mean", "A coarse point has the mean colour (in linear light) of its atoms: the "
                     "colour the atoms blend to from afar, as level 0 looks (by element the "
                     "pink of red, blue and grey atoms)"),
]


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


class MolodDatasetSettings(bpy.types.PropertyGroup):
    lod_path: bpy.props.StringProperty(
        name="LOD file", description="The .lod file this object draws", subtype="FILE_PATH",
        options=_blend_relative_path_options(), update=_lod_path_changed)
    origin_offset: bpy.props.FloatVectorProperty(
        name="Origin offset (Å)", size=3, default=(0.0, 0.0, 0.0), update=_redraw_3d_views,
        description="Added to the file's coordinates, so the object's origin sits at the "
                    "structure's centre")
    lod_mode: bpy.props.EnumProperty(
        name="LOD mode", items=_LOD_MODES, default="AUTO", update=_redraw_3d_views)
    basic_level: bpy.props.IntProperty(
        name="Basic level", min=0, max=7, default=0, update=_redraw_3d_views,
        description="The finest level drawn: raise it to trade detail up close for less GPU "
                    "memory and faster frames")
    render_level: bpy.props.FloatProperty(
        name="Render level", min=0.0, max=7.0, default=0.0, update=_redraw_3d_views,
        description="Manual mode: level drawn; fractions blend towards the next level")
    error_pixels: bpy.props.FloatProperty(
        name="Error (px)", min=0.05, max=64.0, default=1.0, update=_redraw_3d_views,
        description="Auto mode: how far (pixels) a coarser level may stray from the atoms on "
                    "screen; lower is finer and slower")
    distance_threshold: bpy.props.FloatProperty(
        name="Threshold (Å)", min=0.0, default=500.0, update=_redraw_3d_views,
        description="Distance mode: pages beyond this distance from the camera are coarser")
    distance_tolerance: bpy.props.FloatProperty(
        name="Tolerance (Å)", min=0.0, default=100.0, update=_redraw_3d_views,
        description="Distance mode: half-width of the band over which levels blend")
    target_fps: bpy.props.FloatProperty(
        name="Target FPS", min=1.0, max=240.0, default=30.0, update=_redraw_3d_views,
        description="Frame-rate mode: below this rate (molod's own frames, over the last "
                    "second) detail drops one level, at once and then at most every 10 s")
    gpu_budget_mb: bpy.props.FloatProperty(
        name="GPU budget (MB)", min=0.0, default=2048.0, update=_redraw_3d_views,
        description="GPU memory for this data set's pages; pages beyond it are drawn coarsely")
    colour_scheme: bpy.props.EnumProperty(
        name="Colour", default="ELEMENT", update=_redraw_3d_views, items=_COLOUR_SCHEMES,
        description="What the colours show. Residue, Molecule and B-factor need a .lod "
                    "built with them (imports since they were stored)")
    coarse_colour: bpy.props.EnumProperty(
        name="Coarse colour", default=DEFAULT_COARSE, update=_redraw_3d_views,
        items=_COARSE_RULES,
        description="What the colour of a coarse point (a cluster of atoms, at levels "
                    "above 0) means. By B-factor, a cluster always has its atoms' mean "
                    "B-factor")
    chain_groups: bpy.props.CollectionProperty(type=MolodChainGroup)
    chain_group_index: bpy.props.IntProperty(name="Active chain", default=0)
    style: bpy.props.EnumProperty(
        name="Style", default=DEFAULT_STYLE, update=_redraw_3d_views,
        items=[(style.name, style.label, style.description) for style in STYLES.values()])
    sharpness: bpy.props.FloatProperty(
        name="Sharpness", min=0.5, max=16.0, default=DEFAULT_SHARPNESS,
        update=_redraw_3d_views,
        description="Surface style: how closely the surface follows the atoms (16: almost "
                    "the spheres; 0.5: a smooth blob that fills pockets; 1.5: closest to the "
                    "solvent-excluded surface)")
    mesh_spacing: bpy.props.FloatProperty(
        name="Mesh spacing (Å)", min=0.25, max=16.0, default=1.0,
        description="Surface style: grid spacing of the mesh Realize makes (finer: more faces "
                    "and time; raised when the grid would exceed 134M nodes)")
    frustum_culling: bpy.props.BoolProperty(
        name="Frustum culling", default=True, update=_redraw_3d_views,
        description="Skip pages outside the view (off only to compare images)")
    occlusion_culling: bpy.props.BoolProperty(
        name="Occlusion culling", default=True, update=_redraw_3d_views,
        description="Draw front to back and skip blocks of points hidden behind nearer "
                    "ones; the image stays the same")
    debug_overlay: bpy.props.EnumProperty(
        name="Debug overlay", default="NONE", update=_redraw_3d_views,
        items=[("NONE", "None", "No overlay"),
               ("AGE", "LRU age", "Page boxes from green (just drawn) to red (oldest)"),
               ("LEVEL", "Level", "Page boxes from blue (finest) to red (coarsest)")])

    def lod_settings(self):
        """The renderer's :class:`LodSettings` of these properties."""
        return LodSettings(
            mode=self.lod_mode, basic_level=self.basic_level, render_level=self.render_level,
            error_pixels=self.error_pixels, distance_threshold=self.distance_threshold,
            distance_tolerance=self.distance_tolerance, target_fps=self.target_fps)


class MolodSceneSettings(bpy.types.PropertyGroup):
    supersampling: bpy.props.IntProperty(
        name="Supersampling", min=1, max=4, default=1, update=_redraw_3d_views,
        description="Renders (F12, and the Rendered shading of 3D views) draw this many "
                    "samples per pixel edge and average them: antialiasing at the square of "
                    "the cost")
    dof_max_coc: bpy.props.FloatProperty(
        name="Largest blur (px)", min=1.0, max=MAX_COC_LIMIT, default=16.0,
        update=_redraw_3d_views,
        description="Depth of field: the largest circle of confusion drawn, in pixels; "
                    "larger ones are drawn this size (the cost grows with its square)")
    # depth of field in 3D views that do not look through the camera (which has its own)
    viewport_dof: bpy.props.BoolProperty(
        name="Depth of field", default=False, update=_redraw_3d_views,
        description="Blur what lies before and behind the focus in 3D views that do not "
                    "look through the camera (through the camera, its own depth of field "
                    "applies)")
    viewport_dof_focus: bpy.props.EnumProperty(
        name="Focus", default="CURSOR", update=_redraw_3d_views,
        items=[("CURSOR", "3D cursor", "Sharp at the 3D cursor's depth: place the cursor on "
                                       "the part to look at (Shift+right-click)"),
               ("DISTANCE", "Distance", "Sharp at a distance from the view")])
    viewport_dof_distance: bpy.props.FloatProperty(
        name="Focus distance (Å)", min=0.0, default=500.0, update=_redraw_3d_views,
        description="How far from the view the picture is sharp, along the view axis")
    viewport_dof_fstop: bpy.props.FloatProperty(
        name="F-stop", min=0.1, max=1e4, default=2.8, update=_redraw_3d_views,
        description="Lower: a shallower sharp zone and stronger blur, as on a camera")
    ambient_occlusion: bpy.props.BoolProperty(
        name="Ambient occlusion", default=False, update=_redraw_3d_views,
        description="Darken clefts, pockets and the inside of assemblies by how much nearby "
                    "geometry hides them")
    ao_radius: bpy.props.FloatProperty(
        name="Radius (Å)", min=0.1, max=1e4, default=8.0, update=_redraw_3d_views,
        description="How far away geometry still casts shade: a few Å shades between atoms, "
                    "tens of Å whole pockets and grooves")
    ao_intensity: bpy.props.FloatProperty(
        name="Intensity", min=0.0, max=4.0, default=1.0, update=_redraw_3d_views,
        description="How dark the shade is (0: none)")
    edges: bpy.props.BoolProperty(
        name="Edges", default=False, update=_redraw_3d_views,
        description="Outline where depth jumps and darken what lies just behind silhouettes, "
                    "to separate overlapping parts")
    edge_depth_jump: bpy.props.FloatProperty(
        name="Depth jump (Å)", min=0.01, max=1e4, default=2.0, update=_redraw_3d_views,
        description="Depth steps smaller than this draw no line; lines reach their full "
                    "width at four times it")
    outline_width: bpy.props.FloatProperty(
        name="Outline (px)", min=0.0, max=EDGE_MAX_WIDTH, default=2.0,
        update=_redraw_3d_views, description="Width of the outlines at the largest depth jumps")
    outline_strength: bpy.props.FloatProperty(
        name="Outline strength", min=0.0, max=1.0, default=0.8, subtype="FACTOR",
        update=_redraw_3d_views, description="How dark the outlines are")
    halo_width: bpy.props.FloatProperty(
        name="Halo (px)", min=0.0, max=EDGE_MAX_WIDTH, default=4.0, update=_redraw_3d_views,
        description="Width of the shade cast onto what lies behind a silhouette")
    halo_strength: bpy.props.FloatProperty(
        name="Halo strength", min=0.0, max=1.0, default=0.4, subtype="FACTOR",
        update=_redraw_3d_views, description="How dark the halos are")


CLASSES = (MolodChainGroup, MolodDatasetSettings, MolodSceneSettings)

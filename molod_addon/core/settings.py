"""
Every render setting of a data set and of the scene, described once: its name, type, default,
range, unit, the words the UI shows, which mode, style or effect it belongs to and its
command-line flag.

The Blender properties (``blender/properties.py``), the command line's arguments and their
checks (``cli.py``) and which settings the panels show (``blender/ui.py``) are all made from
:data:`SETTINGS`, so that a setting cannot accept one range in Blender and another on the
command line.

Not here: what names a data set rather than how it is drawn (its ``.lod`` path, the offset of
its origin, its chain groups), and the command line's own arguments (image size, camera,
``--grid``, ``--lod``, which sets a mode and its level together).

Pure Python: no ``bpy``, no ``gpu``.
"""

from dataclasses import dataclass
from typing import Optional

from .colouring import DEFAULT_COARSE
from .dof import MAX_COC_LIMIT
from .effects import DEPTH_CUE, EDGE_FULL_HEIGHT, EDGE_JUMP_PIXELS, EDGE_MAX_WIDTH
from .styles import DEFAULT_STYLE, STYLES
from .surface import DEFAULT_SHARPNESS

__all__ = ["Setting", "SETTINGS", "HOLDERS", "KINDS", "UNITS", "FSTOP_RANGE", "setting",
           "held_by", "belonging_to", "shown"]

#: What holds a setting: each data set's Empty (``obj.molod``) or the scene (``scene.molod``).
HOLDERS = ("DATA_SET", "SCENE")
#: The kinds of values, as Blender's properties have them.
KINDS = ("FLOAT", "INT", "BOOL", "ENUM")
#: The units of numbers; "" for a pure number (a level, a ratio, a count, an f-stop).
UNITS = ("Å", "px", "MB", "fps", "")


@dataclass(frozen=True)
class Setting:
    """
    One render setting, as every layer sees it.

    Attributes
    ----------
    name : str
        The Blender property's name (``obj.molod.<name>``, ``scene.molod.<name>``): saved
        .blend files and scripts use it.
    holder : {"DATA_SET", "SCENE"}
        What holds it (:data:`HOLDERS`).
    kind : {"FLOAT", "INT", "BOOL", "ENUM"}
    default : float, int, bool or str
        An ENUM's is the identifier of one of its `items`.
    label : str
        Its name in the UI, with its unit where it has one (``"Error (px)"``).
    description : str
        What it does, in the UI's tooltip and the command line's help.
    unit : str, optional
        A number's unit, one of :data:`UNITS`; None for a BOOL or an ENUM.
    minimum, maximum : float or int, optional
        A number's range, both ends included. None leaves that end open (only a setting
        without a `flag`: the command line refuses what is not finite).
    items : tuple of (str, str, str)
        An ENUM's choices, (identifier, label, description) in the order the UI offers them.
        Appended only: a .blend stores a choice by its position.
    belongs_to : tuple of (str, str or bool)
        (setting name, value) pairs: this one matters only while each named setting has
        that value. For an ENUM (a mode, a style, a focus) panels show it only then; for a
        BOOL (an effect switched on) they show it greyed while it is off.
    flag : str, optional
        Its command-line option (``"--error-pixels"``); None where the command line has none.
        A BOOL's flag turns it from its default to the other value.
    slider : bool
        A number panels draw as a slider: where it lies in its range is what it means (a
        level whose fraction blends towards the next, a darkening). Over 0..1 it is a
        fraction (Blender's FACTOR subtype).
    """

    name: str
    holder: str
    kind: str
    default: object
    label: str
    description: str
    unit: Optional[str] = None
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    items: tuple = ()
    belongs_to: tuple = ()
    flag: Optional[str] = None
    slider: bool = False


#: The finest and coarsest level of a .lod: 8 levels (``preprocess.lodparts.N_LEVELS``).
_LEVELS = (0, 7)
#: The largest distance and size the command line takes, Å, and the largest GPU budget, MB:
#: finite, and far beyond any scene.
_DISTANCE_MAX = 1e9
_BUDGET_MAX_MB = 1e6
#: The range of a lens' f-stop (the viewport's, and the command line's camera's).
FSTOP_RANGE = (0.1, 1e4)


def _data_set(name, kind, default, label, description, **options):
    return Setting(name, "DATA_SET", kind, default, label, description, **options)


def _scene(name, kind, default, label, description, **options):
    return Setting(name, "SCENE", kind, default, label, description, **options)


SETTINGS = (
    _data_set(
        "lod_mode", "ENUM", "AUTO", "LOD mode", "How the level each page is drawn at is chosen",
        items=(("AUTO", "Auto", "Per page, the coarsest level whose error stays within a pixel "
                                "budget"),
               ("MANUAL", "Manual", "One render level for every page"),
               ("DISTANCE", "Distance", "Coarser beyond a distance from the camera, blended "
                                        "over a band"),
               ("FRAMERATE", "Frame rate", "Drops a level while the frame rate stays below a "
                                           "target"))),
    _data_set(
        "basic_level", "INT", 0, "Basic level",
        "The finest level drawn: raise it to trade detail up close for less GPU memory and "
        "faster frames", unit="", minimum=_LEVELS[0], maximum=_LEVELS[1]),
    _data_set(
        "render_level", "FLOAT", 0.0, "Render level",
        "Manual mode: level drawn; fractions blend towards the next level", unit="",
        minimum=float(_LEVELS[0]), maximum=float(_LEVELS[1]),
        belongs_to=(("lod_mode", "MANUAL"),), slider=True),
    # 0.05..64 px, the range the property has had from the start: every render, the command
    # line's too, has been drawn within it (the command line's 0.01..1000 was clamped to it)
    _data_set(
        "error_pixels", "FLOAT", 1.0, "Error (px)",
        "Auto mode: how far (pixels) a coarser level may stray from the atoms on screen; lower "
        "is finer and slower", unit="px", minimum=0.05, maximum=64.0,
        belongs_to=(("lod_mode", "AUTO"),), flag="--error-pixels"),
    _data_set(
        "distance_threshold", "FLOAT", 500.0, "Threshold (Å)",
        "Distance mode: pages beyond this distance from the camera are coarser", unit="Å",
        minimum=0.0, maximum=_DISTANCE_MAX, belongs_to=(("lod_mode", "DISTANCE"),),
        flag="--distance-threshold"),
    _data_set(
        "distance_tolerance", "FLOAT", 100.0, "Tolerance (Å)",
        "Distance mode: half-width of the band over which levels blend", unit="Å",
        minimum=0.0, maximum=_DISTANCE_MAX, belongs_to=(("lod_mode", "DISTANCE"),),
        flag="--distance-tolerance"),
    _data_set(
        "target_fps", "FLOAT", 30.0, "Target FPS",
        "Frame-rate mode: below this rate (molod's own frames, over the last second) detail "
        "drops one level, at once and then at most every 10 s", unit="fps", minimum=1.0,
        maximum=240.0, belongs_to=(("lod_mode", "FRAMERATE"),), flag="--target-fps"),
    # level 3 of 1f2n's assembly is 5,280 spheres for 283,800 atoms (18 Å median error) and
    # still shows its proteins; level 4 (720, 36 Å) is a dozen blobs a page
    _data_set(
        "framerate_floor", "INT", 3, "Coarsest level",
        "Frame-rate mode: detail drops no further than this level; when frames stay below "
        "the target there, the panel says the target is out of reach", unit="",
        minimum=_LEVELS[0], maximum=_LEVELS[1], belongs_to=(("lod_mode", "FRAMERATE"),),
        flag="--framerate-floor"),
    _data_set(
        "gpu_budget_mb", "FLOAT", 2048.0, "GPU budget (MB)",
        "GPU memory for this data set's pages; pages beyond it are drawn coarsely", unit="MB",
        minimum=0.0, maximum=_BUDGET_MAX_MB, flag="--gpu-budget-mb"),
    _data_set(
        "colour_scheme", "ENUM", "CHAIN", "Colour",
        "What the colours show. Residue, Molecule and B-factor need a .lod built with them "
        "(imports since they were stored)",
        items=(("ELEMENT", "Element", "CPK colours by element (Jmol's)"),
               ("CHAIN", "Chain", "One colour per chain (12 hues, repeating)"),
               ("RESIDUE", "Residue", "Amino acids by property (RasMol's amino colours), "
                                      "nucleotides each their own (RasMol's shapely ones), "
                                      "everything else grey"),
               ("ENTITY", "Molecule", "One colour per entity: each distinct polymer, each kind "
                                      "of ligand, the water (PDBx entities, or a PDB file's "
                                      "COMPND molecules)"),
               ("BFACTOR", "B-factor", "Blue (low) through white to red (high), between the "
                                       "data set's 5th and 95th percentile B-factor"),
               ("INGREDIENT", "Ingredient", "One colour per ingredient of an ensemble (a "
                                            "PetWorld virion's proteins and membrane)")),
        flag="--colour"),
    _data_set(
        "coarse_colour", "ENUM", DEFAULT_COARSE, "Coarse colour",
        "What the colour of a coarse point (a cluster of atoms, at levels above 0) means. By "
        "B-factor, a cluster always has its atoms' mean B-factor",
        items=(("MAJORITY", "Majority", "A coarse point (a cluster of atoms, drawn above level "
                                        "0) has the colour most of its atoms have: by element "
                                        "mostly carbon grey. Shows what most of each cluster "
                                        "is, not how the atoms look from afar"),
               ("MEAN", "Mean", "A coarse point has the mean colour (in linear light) of its "
                                "atoms: the colour the atoms blend to from afar, as level 0 "
                                "looks (by element the pink of red, blue and grey atoms)")),
        flag="--coarse-colour"),
    _data_set(
        "style", "ENUM", DEFAULT_STYLE, "Style", "How the atoms are drawn",
        items=tuple((style.name, style.label, style.description) for style in STYLES.values()),
        flag="--style"),
    _data_set(
        "sharpness", "FLOAT", DEFAULT_SHARPNESS, "Sharpness",
        "Surface style: how closely the surface follows the atoms (16: almost the spheres; "
        "0.5: a smooth blob that fills pockets; 1.5: closest to the solvent-excluded surface)",
        unit="", minimum=0.5, maximum=16.0, belongs_to=(("style", "SURFACE"),),
        flag="--sharpness"),
    _data_set(
        "mesh_spacing", "FLOAT", 1.0, "Mesh spacing (Å)",
        "Surface style: grid spacing of the mesh Realize makes (finer: more faces and time; "
        "raised when the grid would exceed 134M nodes)", unit="Å", minimum=0.25,
        maximum=16.0, belongs_to=(("style", "SURFACE"),)),
    _data_set(
        "frustum_culling", "BOOL", True, "Frustum culling",
        "Skip pages outside the view (off only to compare images)", flag="--no-cull"),
    _data_set(
        "occlusion_culling", "BOOL", True, "Occlusion culling",
        "Draw front to back and skip blocks of points hidden behind nearer ones; the image "
        "stays the same", flag="--no-occlusion"),
    _data_set(
        "debug_overlay", "ENUM", "NONE", "Debug overlay", "Boxes around the pages drawn",
        items=(("NONE", "None", "No overlay"),
               ("AGE", "LRU age", "Page boxes from green (just drawn) to red (oldest)"),
               ("LEVEL", "Level", "Page boxes from blue (finest) to red (coarsest)")),
        flag="--overlay"),
    _scene(
        "supersampling", "INT", 1, "Supersampling",
        "Renders (F12, and the Rendered shading of 3D views) draw this many samples per pixel "
        "edge and average them: antialiasing at the square of the cost", unit="", minimum=1,
        maximum=4, flag="--supersampling"),
    # a render farm renders an animation in frame ranges, each in a process of its own:
    # a frame must not depend on the machine or on the frames a process rendered before
    _scene(
        "framerate_in_renders", "ENUM", "AUTO", "Frame-rate mode in renders",
        "How renders (F12, blender -b, a render farm) draw data sets in Frame-rate mode",
        items=(("AUTO", "As Auto", "As Auto mode, from each frame's own camera: every frame "
                                   "the same on any machine and in any split of an animation "
                                   "across processes"),
               ("ADAPT", "Adapt", "Adapt the level over the frames one process renders, as "
                                  "the viewport does: frames depend on the machine's speed "
                                  "and on the frames rendered before them"))),
    _scene(
        "dof_max_coc", "FLOAT", 16.0, "Largest blur (px)",
        "Depth of field: the largest circle of confusion drawn, in pixels; larger ones are "
        "drawn this size (the cost grows with its square)", unit="px", minimum=1.0,
        maximum=MAX_COC_LIMIT, flag="--dof-max-coc"),
    # depth of field in 3D views that do not look through the camera (which has its own)
    _scene(
        "viewport_dof", "BOOL", False, "Depth of field",
        "Blur what lies before and behind the focus in 3D views that do not look through the "
        "camera (through the camera, its own depth of field applies)"),
    _scene(
        "viewport_dof_focus", "ENUM", "CURSOR", "Focus", "Where the picture is sharp",
        items=(("CURSOR", "3D cursor", "Sharp at the 3D cursor's depth: place the cursor on "
                                       "the part to look at (Shift+right-click)"),
               ("DISTANCE", "Distance", "Sharp at a distance from the view")),
        belongs_to=(("viewport_dof", True),)),
    _scene(
        "viewport_dof_distance", "FLOAT", 500.0, "Focus distance (Å)",
        "How far from the view the picture is sharp, along the view axis", unit="Å",
        minimum=0.0, belongs_to=(("viewport_dof", True), ("viewport_dof_focus", "DISTANCE"))),
    _scene(
        "viewport_dof_fstop", "FLOAT", 2.8, "F-stop",
        "Lower: a shallower sharp zone and stronger blur, as on a camera", unit="",
        minimum=FSTOP_RANGE[0], maximum=FSTOP_RANGE[1], belongs_to=(("viewport_dof", True),)),
    _scene(
        "ambient_occlusion", "BOOL", True, "Ambient occlusion",
        "Darken clefts, pockets and the inside of assemblies by how much nearby geometry hides "
        "them", flag="--no-ao"),
    _scene(
        "ao_radius", "FLOAT", 8.0, "Radius (Å)",
        "How far away geometry still casts shade: a few Å shades between atoms, tens of Å "
        "whole pockets and grooves", unit="Å", minimum=0.1, maximum=1e4,
        belongs_to=(("ambient_occlusion", True),), flag="--ao-radius"),
    _scene(
        "ao_intensity", "FLOAT", 1.0, "Intensity", "How dark the shade is (0: none)", unit="",
        minimum=0.0, maximum=4.0, belongs_to=(("ambient_occlusion", True),),
        flag="--ao-intensity"),
    _scene(
        "edges", "BOOL", True, "Edges",
        "Outline where depth jumps and darken what lies just behind silhouettes, to separate "
        "overlapping parts", flag="--no-edges"),
    _scene(
        "edge_depth_jump", "FLOAT", 2.0, "Depth jump (Å)",
        "Depth steps smaller than this draw no line; lines reach their full width at four "
        "times it", unit="Å", minimum=0.01, maximum=1e4, belongs_to=(("edges", True),),
        flag="--edge-depth-jump"),
    _scene(
        "edge_jump_pixels", "FLOAT", EDGE_JUMP_PIXELS, "Depth jump (px)",
        "Depth steps smaller than this many pixel widths (at their depth) draw no line either: "
        "a far view, whose atoms are under a pixel, outlines its parts and not each atom",
        unit="px", minimum=0.0, maximum=64.0, belongs_to=(("edges", True),),
        flag="--edge-jump-pixels"),
    _scene(
        "outline_width", "FLOAT", 2.0, "Outline (px)",
        "Width of the outlines at the largest depth jumps (in an image of Full widths at "
        "rows; shorter ones draw them thinner)", unit="px", minimum=0.0,
        maximum=EDGE_MAX_WIDTH, belongs_to=(("edges", True),), flag="--outline-width"),
    _scene(
        "outline_strength", "FLOAT", 0.8, "Outline strength", "How dark the outlines are",
        unit="", minimum=0.0, maximum=1.0, belongs_to=(("edges", True),),
        flag="--outline-strength", slider=True),
    _scene(
        "depth_cue", "FLOAT", DEPTH_CUE, "Depth cue",
        "How much darker the far end of what is drawn is than its near end: tells near "
        "copies from far ones in a crowded scene (0: none)", unit="", minimum=0.0,
        maximum=1.0, belongs_to=(("edges", True),), flag="--depth-cue", slider=True),
    _scene(
        "halo_width", "FLOAT", 4.0, "Halo (px)",
        "Width of the shade cast onto what lies behind a silhouette (in an image of Full "
        "widths at rows; shorter ones draw it thinner)", unit="px", minimum=0.0,
        maximum=EDGE_MAX_WIDTH, belongs_to=(("edges", True),), flag="--halo-width"),
    _scene(
        "halo_strength", "FLOAT", 0.4, "Halo strength", "How dark the halos are", unit="",
        minimum=0.0, maximum=1.0, belongs_to=(("edges", True),), flag="--halo-strength",
        slider=True),
    _scene(
        "edge_full_height", "INT", EDGE_FULL_HEIGHT, "Full widths at (rows)",
        "The image height at which outlines and halos have their widths; shorter images draw "
        "them thinner in proportion, down to a pixel, so that small renders stay clean",
        unit="", minimum=1, maximum=16384, belongs_to=(("edges", True),),
        flag="--edge-full-height"),
)

_BY_NAME = {setting.name: setting for setting in SETTINGS}


def setting(name):
    """
    The setting called `name`.

    Parameters
    ----------
    name : str

    Returns
    -------
    Setting

    Examples
    --------
    >>> s = setting("error_pixels")
    >>> print(s.minimum, s.maximum, s.unit, s.flag)
    0.05 64.0 px --error-pixels
    """
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"no render setting '{name}' (see molod_addon.core.settings.SETTINGS)"
                       ) from None


def held_by(holder):
    """
    The settings of a data set's Empty or of the scene, in table order.

    Parameters
    ----------
    holder : {"DATA_SET", "SCENE"}

    Returns
    -------
    tuple of Setting
    """
    if holder not in HOLDERS:
        raise ValueError(f"unknown holder '{holder}' (choose from {', '.join(HOLDERS)})")
    return tuple(s for s in SETTINGS if s.holder == holder)


def belonging_to(name):
    """
    The settings that belong to setting `name` (a mode's, a style's or an effect's
    parameters), in table order.

    Examples
    --------
    >>> [s.name for s in belonging_to("lod_mode")][-3:]
    ['distance_tolerance', 'target_fps', 'framerate_floor']
    """
    return tuple(s for s in SETTINGS if any(owner == name for owner, _ in s.belongs_to))


def shown(item, values):
    """
    Whether panels show setting `item` for the values of the other settings in `values`:
    only while each mode, style or focus it belongs to has the choice it belongs to. An
    effect it belongs to may be off (panels show it greyed then).

    Parameters
    ----------
    item : Setting
    values : object
        Has the settings as attributes (a data set's or the scene's property group).

    Returns
    -------
    bool
    """
    return all(getattr(values, owner) == value for owner, value in item.belongs_to
               if _BY_NAME[owner].kind == "ENUM")

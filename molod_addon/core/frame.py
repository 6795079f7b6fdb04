"""
The frame plan: what one frame draws of each item, and the arrays each GPU upload needs, all
worked out without a GPU; and the frame's statistics.

Per item (a data set with its placement and settings) and frame, :func:`plan_item` culls the
page boxes and chooses the levels (:mod:`.selection`), and lets the data set's
:class:`Residency` (its LRU cache of page slots, :mod:`.page_cache`, and its frame-rate level)
assign slots. The render layer turns the plan into textures and draw calls; it reads points
and colours only through :func:`page_arrays` and :func:`overview_arrays`.

Pure numpy: no ``bpy``, no ``gpu``.
"""

from dataclasses import dataclass, field, fields

import numpy as np

from ._preprocess import unpack_points
from .colouring import DEFAULT_COARSE, ChainStyle, Colouring
from .lod import FrameRateLevel, LodSettings
from .occlusion import block_boxes
from .page_cache import CachePlan, PageCache
from .frustum import box_view_depth
from .selection import PageSelection, select_pages
from .styles import DEFAULT_STYLE, STYLES
from .surface import DEFAULT_SHARPNESS

__all__ = ["DrawItem", "Residency", "ItemPlan", "plan_item", "PageArrays", "page_arrays",
           "page_origins", "origin_in_view", "draw_records", "RECORD_TEXELS", "nearest_depth",
           "page_colours", "overview_arrays", "FrameStats", "FRAME_KEYS", "BYTES_PER_POINT"]

#: GPU bytes per point: 16 for the packed point and 4 for its colour.
BYTES_PER_POINT = 20


@dataclass(frozen=True)
class DrawItem:
    """
    One data set to draw.

    Attributes
    ----------
    dataset : Dataset
    model_matrix : ndarray, shape=(4, 4)
        Object space (Å) to world space.
    lod : LodSettings
    colour_scheme : {"ELEMENT", "CHAIN", "RESIDUE", "ENTITY", "BFACTOR"}
        Upper case, as every enumeration of molod (LOD modes, overlays) and Blender's. A
        scheme the file has no field for is drawn by element (the UI says why).
    coarse_colour : {"MAJORITY", "MEAN"}
        How a coarse point gets one colour from its atoms (:mod:`.colouring`).
    chain_style : ChainStyle
        Chain groups hidden or in a colour of the user's.
    gpu_budget_mb : float
        GPU memory for this data set's page slots, MB.
    overlay : {"NONE", "AGE", "LEVEL"}
        Debug overlay of page boxes: by LRU age (green recent, red old) or by level drawn.
    cull : bool
        Skip pages whose boxes lie outside the view frustum.
    occlusion : bool
        Skip blocks of points hidden behind points drawn nearer (:mod:`.occlusion`); the
        image stays the same.
    name : str
        What the caller calls it (the Blender object's name), for its statistics.
    style : str
        The id of its render style (a key of :data:`.styles.STYLES`): van der Waals
        spheres, or the Gaussian surface of the points drawn (:mod:`.surface`).
    sharpness : float
        SURFACE: the Gaussian's sharpness s (> 0; larger is closer to the spheres).
    tint : tuple of 3 float
        Linear-light factors on every colour drawn: the shade of this copy of the data set
        (:func:`.palette.copy_tint`), so that copies side by side differ.
    """

    dataset: object
    model_matrix: np.ndarray
    lod: LodSettings = LodSettings()
    colour_scheme: str = "CHAIN"
    coarse_colour: str = DEFAULT_COARSE
    chain_style: ChainStyle = ChainStyle()
    gpu_budget_mb: float = 2048.0
    overlay: str = "NONE"
    cull: bool = True
    occlusion: bool = True
    name: str = ""
    style: str = DEFAULT_STYLE
    sharpness: float = DEFAULT_SHARPNESS
    tint: tuple = (1.0, 1.0, 1.0)

    def __post_init__(self):
        if self.style not in STYLES:
            raise ValueError(f"unknown style '{self.style}' (choose from {', '.join(STYLES)})")
        if not self.sharpness > 0:  # (false for nan too)
            raise ValueError(f"the surface's sharpness must be > 0 (got {self.sharpness})")

    @property
    def error_scale(self):
        """How many times Auto counts a level's recorded error: its style's
        (:attr:`.styles.Style.error_scale`)."""
        return STYLES[self.style].error_scale

    @property
    def colouring(self):
        """The :class:`~.colouring.Colouring` the item is drawn with (by element where the
        file lacks its scheme's field)."""
        scheme = self.colour_scheme
        if scheme not in getattr(self.dataset, "colour_schemes", (scheme,)):
            scheme = "ELEMENT"
        return Colouring(scheme, self.coarse_colour, self.chain_style)

    @property
    def slot_key(self):
        """What the page slots' sizes depend on: items with the same key can take over each
        other's GPU pages, recolouring them (:attr:`residency_key` without the colouring)."""
        return (self.dataset, min(self.lod.basic_level, self.dataset.n_levels - 1),
                float(self.gpu_budget_mb))

    @property
    def residency_key(self):
        """What the page slots depend on: items with the same key share their GPU pages
        (duplicated objects, one data set in two views)."""
        return (*self.slot_key, self.colouring)


class Residency:
    """
    What a data set keeps between frames for one set of slot parameters
    (:attr:`DrawItem.residency_key`): the LRU cache of its page slots and its frame-rate
    level. Slots are sized for the basic level and the next coarser one; the overview (one
    sphere per page, always resident) comes out of the budget first.

    A slot holds what a key names (:meth:`keys`). In a flattened data set the key is the
    page, and a page drawn at another level fills its slot again. In an instanced one the
    copies of a stored page share it: the key is the stored page, its level and the class of
    copies that look alike (:meth:`~.dataset.Dataset.chain_classes`), so one copy drawn near
    and another far hold two slots, and every copy at one level draws from one.
    """

    def __init__(self, item):
        dataset, lod = item.dataset, item.lod
        basic = min(lod.basic_level, dataset.n_levels - 1)
        coarser = min(basic + 1, dataset.n_levels - 1)
        self.slot_bytes = BYTES_PER_POINT * int(
            dataset.counts[:, basic].max() + dataset.counts[:, coarser].max())
        self.overview_bytes = BYTES_PER_POINT * int(dataset.counts[:, -1].sum())
        budget = item.gpu_budget_mb * 1e6 - self.overview_bytes
        n_slots = int(max(budget, 0) // self.slot_bytes)
        if dataset.instanced:
            n_stored = len(dataset.stored_box_min)
            n_keys = dataset.chain_classes("CHAIN")[1] * n_stored * dataset.n_levels
        else:
            n_keys = dataset.n_pages
        self.cache = PageCache(n_keys, min(n_slots, n_keys))
        self.framerate = FrameRateLevel(basic, dataset.n_levels - 1)

    @staticmethod
    def keys(dataset, pages, levels, colouring):
        """The slot key of each of `pages` drawn at `levels` (int arrays) in `colouring`."""
        pages = np.asarray(pages, np.int64)
        if not dataset.instanced:
            return pages
        classes, _ = dataset.chain_classes(colouring)
        n_stored = len(dataset.stored_box_min)
        return ((classes[dataset.page_instance[pages]] * n_stored + dataset.stored_page[pages])
                * dataset.n_levels + np.asarray(levels, np.int64))


@dataclass
class ItemPlan:
    """
    What one frame draws of one item.

    Attributes
    ----------
    item : DrawItem
    residency : Residency
    model_view : ndarray, shape=(4, 4)
        Object (Å) to view.
    selection : PageSelection
        Visible pages, nearest first, with their levels and blends.
    cache : CachePlan
        Slots to fill (by key, :meth:`Residency.keys`), keys drawn from slots and keys
        drawn from the overview.
    keys : ndarray, dtype=int64
        The slot key of each page of `selection`.
    drawn, overflow : ndarray, dtype=int64
        Pages drawn from their slots, and visible pages drawn at the coarsest level (over
        the budget, or their upload failed); see :meth:`retire`.
    drawn_keys : ndarray, dtype=int64
        The slot key of each page of `drawn`.
    """

    item: DrawItem
    residency: Residency
    model_view: np.ndarray
    selection: PageSelection
    cache: CachePlan
    keys: np.ndarray
    drawn: np.ndarray
    overflow: np.ndarray
    drawn_keys: np.ndarray

    def upload_arrays(self):
        """The uploads of the plan, one at a time: ``(key, slot, PageArrays)``, each of the
        first visible page with that key."""
        item = self.item
        colouring = item.colouring
        first_page = dict(zip(self.keys[::-1].tolist(), self.selection.pages[::-1].tolist()))
        for key, slot, level in self.cache.uploads:
            yield key, slot, page_arrays(item.dataset, first_page[key], level, colouring)

    def retire(self, keys):
        """The slots of `keys` could not be filled (they are retired): draw their pages as
        overflow."""
        if len(keys):
            lost = self.residency.cache.page_slot[self.drawn_keys] < 0
            self.overflow = np.concatenate([self.overflow, self.drawn[lost]])
            self.drawn, self.drawn_keys = self.drawn[~lost], self.drawn_keys[~lost]

    def blends(self):
        """Blend (0..1) of each page of :attr:`drawn`, in that order."""
        blend_of = dict(zip(self.selection.pages.tolist(), self.selection.blend.tolist()))
        return [float(blend_of[page]) for page in self.drawn.tolist()]

    def page_model_views(self, pages):
        """Prototype coordinates (Å) to view of each of `pages`: float64, (n, 4, 4)."""
        return np.einsum("ij,njk->nik", self.model_view,
                         self.item.dataset.page_transform(pages))

    def drawn_levels(self):
        """The level each page of `selection` is drawn at this frame: its slot's, or the
        coarsest for one drawn from the overview; int64, (n,)."""
        cache, dataset = self.residency.cache, self.item.dataset
        levels = np.full(len(self.keys), dataset.n_levels - 1, np.int64)
        resident = cache.page_slot[self.keys] >= 0
        levels[resident] = cache.page_level[self.keys[resident]]
        return levels


def plan_item(item, residency, view, projection, output_height, frame_seconds=None, now=0.0,
              frame=None):
    """
    Plan one item's frame: cull, choose levels, assign slots (the cache's LRU state moves on).

    Parameters
    ----------
    item : DrawItem
    residency : Residency
        The item's, kept by the caller between frames.
    view, projection : ndarray, shape=(4, 4)
        World to view, view to clip.
    output_height : int
        Height in pixels of the image the levels are chosen for.
    frame_seconds : float, optional
        Duration of the previous frame (FRAMERATE mode), None for the first.
    now : float
        Seconds on a monotonic clock (FRAMERATE mode).
    frame : int, optional
        The renderer's frame number, shared by the items of one frame
        (:meth:`.page_cache.PageCache.plan`).

    Returns
    -------
    ItemPlan
    """
    lod = item.lod
    model_view = np.asarray(view, np.float64) @ np.asarray(item.model_matrix, np.float64)
    if lod.mode == "FRAMERATE" and frame_seconds is not None:
        residency.framerate.update(frame_seconds, now, lod.target_fps, lod.framerate_floor)
    dataset = item.dataset
    selection = select_pages(dataset, lod, model_view, projection, output_height,
                             item.cull, residency.framerate.level, item.error_scale)
    keys = Residency.keys(dataset, selection.pages, selection.fine, item.colouring)
    if not dataset.instanced:
        cache = residency.cache.plan(selection.pages, selection.fine, frame)
        return ItemPlan(item, residency, model_view, selection, cache, keys, cache.drawn,
                        cache.overflow, cache.drawn)
    # each key once, where its nearest page puts it; its level is part of it
    unique, first = np.unique(keys, return_index=True)
    wanted = unique[np.argsort(first, kind="stable")]
    cache = residency.cache.plan(wanted, wanted % dataset.n_levels, frame)
    has_slot = np.isin(keys, cache.drawn)
    return ItemPlan(item, residency, model_view, selection, cache, keys,
                    selection.pages[has_slot], selection.pages[~has_slot], keys[has_slot])


def nearest_depth(plan):
    """
    The nearest view depth (view units) that anything `plan` draws may reach: the nearest
    corner of its visible pages' boxes (of every level), grown by the reach of its style
    around the largest sphere a box can hold (half its smallest side; the surface's spheres
    of influence, :attr:`.styles.Style.reach_in_radii`). inf when it draws nothing; 0 or
    less where a box reaches the camera plane.
    """
    dataset, pages = plan.item.dataset, plan.selection.pages
    if not len(pages):
        return np.inf
    # the boxes where the pages are placed (a copy's encloses it: never farther than it)
    low = dataset.box_min[pages].astype(np.float64)
    high = dataset.box_max[pages].astype(np.float64)
    reach = STYLES[plan.item.style].reach_in_radii(plan.item)
    if reach != 1.0:
        margin = (reach - 1) * (high - low).min(axis=1, keepdims=True) / 2
        low, high = low - margin, high + margin
    near, _ = box_view_depth(low, high, plan.model_view)
    return float(near.min())


@dataclass(frozen=True)
class PageArrays:
    """
    What the GPU holds of one page at one level.

    Attributes
    ----------
    level : int
    points, parents : ndarray, dtype=uint32, shape=(k, 4) and (m, 4)
        Packed points of the level and of the next coarser one (:mod:`preprocess.pointcode`).
    colours, parent_colours : ndarray, dtype=uint32, shape=(k,) and (m,)
        RGBA8 of each (:meth:`~.dataset.Dataset.colours`).
    blocks, blended_blocks : ndarray, dtype=float32, shape=(b, 2, 3)
        Boxes (Å) of the level's blocks, unblended and around every blend towards the
        parents (:func:`~.occlusion.block_boxes`).
    origin : ndarray, dtype=float32, shape=(3,)
        The page's origin (:func:`page_origins`).
    """

    level: int
    points: np.ndarray
    parents: np.ndarray
    colours: np.ndarray
    parent_colours: np.ndarray
    blocks: np.ndarray
    blended_blocks: np.ndarray
    origin: np.ndarray

    @property
    def nbytes(self):
        """GPU bytes of the page's two levels."""
        return BYTES_PER_POINT * (len(self.points) + len(self.parents))


def page_arrays(dataset, page, level, colouring):
    """The :class:`PageArrays` of `page` at `level` of `dataset`, coloured by `colouring`
    (a :class:`~.colouring.Colouring` or a scheme's name)."""
    parent_level = min(level + 1, dataset.n_levels - 1)
    points = dataset.points(page, level)
    parents = dataset.points(page, parent_level)
    position, radius, parent, _ = unpack_points(points)
    parent_position, parent_radius, _, _ = unpack_points(parents)
    blocks, blended_blocks = block_boxes(position, radius, parent_position[parent],
                                         parent_radius[parent])
    return PageArrays(level, points, parents, *page_colours(dataset, page, level, colouring),
                      blocks, blended_blocks, page_origins(dataset)[page])


def page_origins(dataset):
    """
    The origin of each page: the centre of its stored box, as float32 (Å, in its
    prototype's coordinates for an instanced data set; shape (n_pages, 3)).

    The shaders place a page's points relative to it: a float32 point minus a float32 origin
    near it is exact (Sterbenz), and the origin's view-space position is worked out in
    float64 (:func:`origin_in_view`), so no float32 sum of large terms (a structure 10⁶ Å
    from the origin, seen from close by, cancels 10⁶ Å against 10⁶ Å) ever rounds away the
    ångströms that are drawn.
    """
    centre = (dataset.stored_box_min.astype(np.float64)
              + dataset.stored_box_max.astype(np.float64)) / 2
    return centre.astype(np.float32)[dataset.stored_page]


def origin_in_view(model_view, origin):
    """Where `origin` (Å, (3,)) lies in view space under `model_view`, in float64."""
    model_view = np.asarray(model_view, np.float64)
    return model_view[:3, :3] @ np.asarray(origin, np.float64) + model_view[:3, 3]


#: RGBA32F texels of one record of :func:`draw_records`.
RECORD_TEXELS = 5


def draw_records(model_views, origins, blends, first_points=0):
    """
    What the impostor vertex stage reads of each page it draws: one instanced draw places
    every copy of a stored page held at one level, and the copies differ by these alone.

    Parameters
    ----------
    model_views : ndarray, shape=(n, 4, 4)
        Each page's prototype coordinates (Å) to view, float64.
    origins : ndarray, shape=(n, 3)
        Each page's origin (:func:`page_origins`), float32, Å.
    blends : array_like, shape=(n,)
        Each page's blend towards its parents, 0..1.
    first_points : int or array_like of int, shape=(n,)
        Index of each page's first point in the texture its draw reads (0 for a page's own
        textures; the page for the overview, one sphere per page).

    Returns
    -------
    ndarray, dtype=float32, shape=(n, RECORD_TEXELS, 4)
        Texels 0–2: the model-view's first three columns (its rotation and scale) in xyz;
        texel 3: the origin's view-space position, worked out in float64
        (:func:`origin_in_view`), and the blend in w; texel 4: the origin and, in w, the
        bits of the first point's index (uint32).
    """
    model_views = np.asarray(model_views, np.float64).reshape(-1, 4, 4)
    origins = np.asarray(origins, np.float32).reshape(-1, 3)
    n = len(model_views)
    records = np.zeros((n, RECORD_TEXELS, 4), np.float32)
    records[:, :3, :3] = np.swapaxes(model_views[:, :3, :3], 1, 2)  # texel k: column k
    records[:, 3, :3] = (np.einsum("nij,nj->ni", model_views[:, :3, :3],
                                   origins.astype(np.float64)) + model_views[:, :3, 3])
    records[:, 3, 3] = np.broadcast_to(np.asarray(blends, np.float32), (n,))
    records[:, 4, :3] = origins
    first = np.broadcast_to(np.asarray(first_points, np.int64), (n,)).astype(np.uint32)
    records[:, 4, 3] = first.view(np.float32)
    return records


def page_colours(dataset, page, level, colouring):
    """The colours of `page` at `level` and at the next coarser level (its parents), as
    :class:`PageArrays` holds them: what a new colouring uploads again."""
    parent_level = min(level + 1, dataset.n_levels - 1)
    return (dataset.colours(page, level, colouring),
            dataset.colours(page, parent_level, colouring))


def overview_arrays(dataset, colouring, pages=None):
    """
    The coarsest level of every page, page after page: packed points (uint32, (n_pages, 4),
    in each page's prototype coordinates) and their RGBA8 colours (uint32, (n_pages,)); with
    `pages`, only those pages' colours (uint32, (len(pages),)) and no points. The copies of a
    stored page that look alike are coloured once.
    """
    top = dataset.n_levels - 1
    every = pages is None
    pages = np.arange(dataset.n_pages) if every else np.asarray(pages, np.int64)
    keys = Residency.keys(dataset, pages, np.full(len(pages), top), colouring)
    unique, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    colours = np.array([dataset.colours(int(pages[i]), top, colouring)[0] for i in first],
                       np.uint32)[inverse.ravel()]
    if not every:
        return colours
    return dataset.top_spheres(), colours


@dataclass
class FrameStats:
    """
    What a frame did, summed over its items; :attr:`items` holds each item's own. The keys
    of :meth:`as_dict` are those of ``python -m molod_addon render --stats``.

    Attributes
    ----------
    points_total, pages_total : int
        Atoms and pages of the data sets.
    points_drawn : int
        Points drawn, at every level.
    points_drawn_per_level : dict of int to int
        Points drawn by level.
    points_selected : int
        Points of the visible pages at their levels (drawn + occluded).
    points_occluded : int
        Points of blocks skipped as hidden, or wholly off screen.
    occlusion_passes : int
        Depth bands drawn.
    draw_calls : int
        Draws of points by the impostor pass: each draws every copy of a stored page held
        at one level (or their blocks of one depth band), or every sphere of the overview.
    pages_visible, pages_resident, pages_uploaded, pages_overflow : int
        Pages inside the view, in GPU slots, uploaded this frame, drawn coarsest for want
        of a slot.
    pages_recoloured : int
        Resident pages whose colours alone were uploaded again this frame (a new colour
        scheme, coarse rule, or chains shown, hidden or recoloured).
    gpu_bytes, slots : int
        GPU memory of the pages, and page slots. The frame's count the pages that items of
        one file share (duplicated objects) once; pages_resident too.
    surface_entries, surface_capacity, surface_overflow : int
        The Gaussian surface's list entries pushed this frame, the entries the storage
        holds, and those left out for want of room (frame totals; 0 in items).
    surface_max_list : int
        Longest list of one pixel.
    surface_points : int
        Points drawn as spheres of influence to build the lists.
    frame_ms : float
        Wall time of the frame, GPU included.
    errors : list of str
        One line for each data set that could not be drawn (each names its file).
    items : list of FrameStats
    """

    points_total: int = 0
    points_drawn: int = 0
    points_drawn_per_level: dict = field(default_factory=dict)
    points_selected: int = 0
    points_occluded: int = 0
    occlusion_passes: int = 0
    draw_calls: int = 0
    pages_total: int = 0
    pages_visible: int = 0
    pages_resident: int = 0
    pages_uploaded: int = 0
    pages_overflow: int = 0
    pages_recoloured: int = 0
    gpu_bytes: int = 0
    slots: int = 0
    surface_entries: int = 0
    surface_capacity: int = 0
    surface_overflow: int = 0
    surface_max_list: int = 0
    surface_points: int = 0
    frame_ms: float = 0.0
    errors: list = field(default_factory=list)
    items: list = field(default_factory=list)

    def count_level(self, level, points):
        """Add `points` drawn at `level`."""
        if points:
            self.points_drawn_per_level[level] = (
                self.points_drawn_per_level.get(level, 0) + int(points))
            self.points_drawn += int(points)

    def add(self, item):
        """Add an item's statistics to the frame's (all but frame_ms) and keep them."""
        for name in _COUNTS:
            setattr(self, name, getattr(self, name) + getattr(item, name))
        for level, points in item.points_drawn_per_level.items():
            self.points_drawn_per_level[level] = self.points_drawn_per_level.get(level, 0) + points
        self.errors.extend(item.errors)
        self.items.append(item)

    def as_dict(self):
        """The documented JSON form: levels as strings, in increasing order; items without
        their own items."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["points_drawn_per_level"] = {
            str(level): points for level, points in sorted(self.points_drawn_per_level.items())}
        values["errors"] = list(self.errors)
        values["items"] = [{key: value for key, value in item.as_dict().items()
                            if key != "items"} for item in self.items]
        return values


_COUNTS = tuple(f.name for f in fields(FrameStats) if f.type is int)
#: What a frame has as a whole rather than per item: its time and its surface lists.
FRAME_KEYS = ("frame_ms",) + tuple(f.name for f in fields(FrameStats)
                                   if f.name.startswith("surface_"))

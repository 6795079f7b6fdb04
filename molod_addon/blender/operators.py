"""
Operators: import a structure (fetching and preprocessing it off the UI thread), open a
``.lod``, collect the .blend's ``.lod`` files beside it, rebuild a data set's ``.lod`` from
the structure file it keeps, realize the current level-of-detail selection as Blender
geometry for Cycles and EEVEE, frame the selected data sets with the scene camera.

A data set is an Empty whose ``molod`` settings name its ``.lod`` file; the file's
coordinates (Å) are centred on the Empty's origin and scaled by
:data:`~..core.units.BLENDER_UNITS_PER_ANGSTROM`, so moving, rotating, scaling, hiding, duplicating and
deleting the Empty do what they do to any object.
"""

import os
import stat
import time
from pathlib import Path

import bpy
import numpy as np

from . import external_data, preferences
from . import scene as molod_scene
from .styles import BLENDER_STYLES
from ..core import fetch, framing, import_job, placement
from ..core._preprocess import FORMATS, PREPROCESS_VERSION, structure_stem
from ..core.assembly_listing import DEPOSITED_MODEL, AssemblyListing, assembly_line
from ..core.collect import COLLECT_FOLDER
from ..core.errors import InputError, LodFormatError
from ..core.units import BLENDER_UNITS_PER_ANGSTROM

__all__ = ["add_dataset_object", "cancel_imports", "cancel_listings", "user_cache_dir",
           "REALIZED_FRAMES", "CLASSES"]

#: A realized object's custom property: the first and last frame Realize made it for.
REALIZED_FRAMES = "molod_realized_frames"

#: Imports still running: cancelled when a file is loaded or the extension unregisters.
_RUNNING = set()
# Assembly listings of structure files, by (path, mtime); the import dialog asks on every
# redraw, and each file is read once, in a child process.
_LISTINGS = {}
_PACKAGE_ROOT = Path(__file__).resolve().parents[2]
#: Where PDB entries are fetched from (BinaryCIF, :mod:`..core.fetch`); tests point it at a
#: local server.
_PDB_URL = fetch.RCSB_URL
_METHODS = [("centroid", "Centroid", "Lowest error for its size; the default"),
            ("median", "Median", "Like centroid, weighted by cluster count"),
            ("ward", "Ward", "More, rounder clusters; 30 % slower"),
            ("single", "Single", "Fastest; chains clusters (large errors)")]
_ALTLOCS = [("first", "First", "The first alternate location of each residue; the default"),
            ("occupancy", "Highest occupancy",
             "The alternate location of highest occupancy in each residue"),
            ("all", "All", "Every alternate location, each as an atom of its own")]
#: The import dialog's file filter: every ending of a structure format, and any .gz (each
#: format is also read gzipped; the filter cannot say which ending comes before it).
_STRUCTURE_GLOB = ";".join(f"*{ending}" for ending in FORMATS) + ";*.gz"


def add_dataset_object(context, path, name=None):
    """
    A new Empty drawing the ``.lod`` at `path`, at the 3D cursor (beside the data sets
    already there, if any: :func:`~..core.placement.place_beside`), its cube display the
    bounding cube of the atoms.

    Raises
    ------
    LodFormatError
        The file cannot be opened (message names it).
    """
    dataset = molod_scene.open_dataset(path)
    low, high = dataset.atom_bounds()  # not the coarse levels' larger spheres
    holder = bpy.data.objects.new(name or Path(path).stem, None)
    holder.empty_display_type = "CUBE"
    holder.empty_display_size = float((high - low).max() / 2)  # the cube's half-size, Å
    holder.scale = (BLENDER_UNITS_PER_ANGSTROM,) * 3
    holder.location = placement.place_beside(
        (high - low) / 2 * BLENDER_UNITS_PER_ANGSTROM, context.scene.cursor.location,
        _occupied(context.scene))
    settings = holder.molod
    settings.lod_path = external_data.stored_path(path)
    settings.origin_offset = (-(low + high) / 2).tolist()
    context.collection.objects.link(holder)
    for selected in context.selected_objects:
        selected.select_set(False)
    holder.select_set(True)
    context.view_layer.objects.active = holder
    return holder


def _occupied(scene):
    """World boxes (k, 2, 3) of the scene's data sets that can be opened."""
    boxes = []
    for obj in scene.objects:
        if obj.type == "EMPTY" and obj.molod.lod_path:
            try:
                boxes.append(placement.world_box(*molod_scene.dataset_box(obj)))
            except LodFormatError:  # a missing file takes no room
                continue
    return np.reshape(boxes, (-1, 2, 3))


def cancel_imports():
    """Stop every running import; nothing is written."""
    for job in list(_RUNNING):
        job.cancel()
    _RUNNING.clear()


def _listing(path):
    """The :class:`AssemblyListing` of a structure file, started on first use; None when no
    structure file is chosen."""
    try:
        status = os.stat(path)
    except OSError:
        return None
    if not stat.S_ISREG(status.st_mode):  # a folder, while the browser is in it
        return None
    key = (path, status.st_mtime_ns)
    if key not in _LISTINGS:
        _LISTINGS[key] = AssemblyListing(path, _PACKAGE_ROOT)
        if not bpy.app.timers.is_registered(_redraw_when_listed):
            bpy.app.timers.register(_redraw_when_listed, first_interval=0.2)
    return _LISTINGS[key]


def _redraw_when_listed():
    """Timer: redraw the file browsers once a listing has arrived (the dialog shows it
    without waiting for the mouse); ends when none is running."""
    running = [listing for listing in _LISTINGS.values() if listing.state == "running"]
    if not any(listing.poll() != "running" for listing in running):
        return 0.2 if running else None
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "FILE_BROWSER":
                area.tag_redraw()
    return 0.2 if any(listing.state == "running" for listing in running) else None


def _search_assemblies(self, context, edit_text):
    listing = _listing(self.filepath)
    if listing is None or listing.poll() != "done":
        return []
    return [(entry["id"], assembly_line(entry)) for entry in listing.assemblies
            if entry["id"].startswith(edit_text)]


def cancel_listings():
    """Stop every assembly listing still running (the extension unregisters)."""
    for listing in _LISTINGS.values():
        listing.cancel()
    _LISTINGS.clear()
    if bpy.app.timers.is_registered(_redraw_when_listed):
        bpy.app.timers.unregister(_redraw_when_listed)


def user_cache_dir():
    """The extension's user folder (kept across updates), or Blender's config folder when
    molod runs as a plain add-on or from a checkout."""
    parts = __package__.split(".")  # bl_ext.REPOSITORY.molod.molod_addon.blender
    if parts[0] == "bl_ext":
        return Path(bpy.utils.extension_path_user(".".join(parts[:3]), path="cache",
                                                  create=True))
    return Path(bpy.utils.user_resource("CONFIG", path="molod/cache", create=True))


def _active_data_set(operator, context):
    """The poll of operators on the active data set: whether there is one, else why not."""
    obj = context.active_object
    if obj is not None and obj.molod.lod_path:
        return True
    operator.poll_message_set("Make a data set (an Empty with a .lod) active")
    return False


class _BuildingOperator:
    """
    What the import and Rebuild share: their :class:`~..core.import_job.ImportJob` (in
    ``self._job``) run to its end. Scripts and background mode wait for it (the build is
    still a child process); otherwise a timer polls it while the UI stays live, with its
    progress in the status bar and Blender's progress indicator, and Esc cancels it.
    Subclasses say what they do (:attr:`doing`) and what follows a finished job
    (``_done(context)``).
    """

    #: The operation, as messages name it.
    doing = "build"

    def _run(self, context):
        """Run ``self._job`` (started); returns what ``execute`` returns."""
        if self._job.state != "running":  # in the cache, or refused before building
            return self._end(context)
        _RUNNING.add(self._job)
        if bpy.app.background or context.window is None:
            self._job.wait()
            return self._end(context)
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.25, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        self._status(context)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self._job.cancel()
        elif event.type != "TIMER":
            return {"PASS_THROUGH"}
        if self._job.poll() == "running":
            context.window_manager.progress_update(int(100 * (self._job.fraction or 0)))
            self._status(context)
            return {"PASS_THROUGH"}
        context.window_manager.event_timer_remove(self._timer)
        context.window_manager.progress_end()
        context.workspace.status_text_set(None)
        return self._end(context)

    def cancel(self, context):  # Blender ends the operator (file loaded, window closed)
        job = getattr(self, "_job", None)  # None: the file browser was cancelled
        if job is None:
            return
        job.cancel()
        _RUNNING.discard(job)
        context.window_manager.event_timer_remove(self._timer)
        context.window_manager.progress_end()
        if getattr(context, "workspace", None) is not None:
            context.workspace.status_text_set(None)
        # reports of an operator Blender ends itself are not shown: the console gets it
        print(f"molod: warning: {job.name}: {self.doing} cancelled (Blender ended it); "
              "nothing written")

    def _status(self, context):
        fraction = self._job.fraction  # None: a download of unknown length
        share = "" if fraction is None else f" ({100 * fraction:.0f} %)"
        context.workspace.status_text_set(
            f"molod: {Path(self._job.name).name}: {self._job.stage}{share}, Esc to cancel")

    def _end(self, context):
        _RUNNING.discard(self._job)
        if self._job.state == "cancelled":
            self.report({"WARNING"}, f"{self._job.name}: {self.doing} cancelled; nothing "
                                     "written")
            return {"CANCELLED"}
        if self._job.state == "failed":
            self.report({"ERROR"}, self._failed(self._job.error))
            return {"CANCELLED"}
        return self._done(context)

    def _failed(self, error):
        """The line a failed job reports (its error, naming the file)."""
        return error


def _default_cache_location():
    """Where an import caches its file unless told: beside the .blend once it is saved, so
    that the .blend's folder travels with what it draws; in the user folder before."""
    return "BLEND" if bpy.data.filepath else "USER"


class MOLOD_OT_import_structure(_BuildingOperator, bpy.types.Operator):
    """Preprocess a PDB, mmCIF or BinaryCIF file into levels of detail and add it"""

    bl_idname = "molod.import_structure"
    bl_label = "Import"  # the file browser's confirm button; menus name the format
    # Not REGISTER: the build finishes asynchronously (modal), and Blender's redo (Adjust Last
    # Operation) calls execute() again after undoing, where an operator cannot go modal (it
    # crashed Blender). As Blender's own FBX and OBJ importers, the settings are chosen in the
    # file browser; the data set added is still one undo step.
    bl_options = {"UNDO"}
    doing = "import"

    filepath: bpy.props.StringProperty(subtype="FILE_PATH", options={"SKIP_SAVE"})
    filter_glob: bpy.props.StringProperty(default=_STRUCTURE_GLOB, options={"HIDDEN"})
    pdb_id: bpy.props.StringProperty(
        name="PDB ID", options={"SKIP_SAVE"},
        description="Fetch this entry from the RCSB PDB instead of opening a file "
                    "(needs online access, Preferences > System)")
    assembly: bpy.props.StringProperty(
        name="Assembly", search=_search_assemblies, options={"SKIP_SAVE"},
        description="Biological assembly to build; empty for the deposited model")
    max_atoms_per_page: bpy.props.IntProperty(
        name="Atoms per page", min=1, max=32768, default=32768,
        description="Most atoms in one page of the level-of-detail file: smaller pages let "
                    "the view skip and coarsen more precisely, at more pages to manage")
    method: bpy.props.EnumProperty(name="Clustering", items=_METHODS, default="centroid")
    altloc: bpy.props.EnumProperty(
        name="Altlocs", items=_ALTLOCS, default="first",
        description="Which of an atom's alternate locations (altlocs) to keep, where the "
                    "file gives several")
    instanced: bpy.props.BoolProperty(
        name="Copies as instances", default=True,
        description="Store the assembly's unit once and each copy as a transform of it "
                    "(off: every copy's atoms, a file as large as the assembly)")
    # not remembered between imports (SKIP_SAVE): unless set, it is Beside the .blend once
    # the .blend is saved, the User folder before (_default_cache_location)
    cache_location: bpy.props.EnumProperty(
        name="Cache", default="USER", options={"SKIP_SAVE"},
        description="Where the level-of-detail file is kept (default: beside the .blend "
                    "once it is saved, so that its folder travels with it)",
        items=[("USER", "User folder", "In the extension's user folder, shared by all files; "
                                       "the .blend refers to it by an absolute path"),
               ("BLEND", "Beside the .blend", "In molod_cache/ beside the saved .blend, "
                                              "which refers to it by a relative path")])

    def invoke(self, context, event):
        if not self.properties.is_property_set("cache_location"):
            self.cache_location = _default_cache_location()
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    #: The file browser's settings, in order, and how each is drawn: "SPLIT", its name in
    #: the label column (two fifths of the narrow sidebar); "WHOLE", its name within a field
    #: or beside a checkbox the sidebar's width. A name that does not fit its place is cut
    #: off (the GUI check measures each against the real sidebar).
    DIALOG = (("pdb_id", "SPLIT"), ("assembly", "SPLIT"), ("max_atoms_per_page", "WHOLE"),
              ("method", "SPLIT"), ("altloc", "SPLIT"), ("instanced", "WHOLE"),
              ("cache_location", "SPLIT"))

    def draw(self, context):
        layout = self.layout
        for name, place in self.DIALOG:
            if name == "pdb_id" and not bpy.app.online_access:
                continue
            row = layout.row()
            row.use_property_split = place == "SPLIT"
            row.prop(self, name)
            if name == "assembly":
                self._draw_assemblies(layout.column(align=True))

    def _draw_assemblies(self, column):
        listing = _listing(self.filepath)
        if listing is None:
            return
        state = listing.poll()
        if state == "running":
            column.label(text="Reading the file's assemblies…", icon="TIME")
        elif state == "failed":
            column.label(text=listing.error, icon="ERROR")
        else:
            column.label(text=DEPOSITED_MODEL, icon="INFO")
            for entry in listing.assemblies:
                column.label(text=assembly_line(entry))

    def execute(self, context):
        if not self.properties.is_property_set("cache_location"):
            self.cache_location = _default_cache_location()
        try:
            self._job = self._import_job()
        except InputError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        return self._run(context)

    def _done(self, context):
        return self._add(context, self._job.output, reused=self._job.reused)

    def _add(self, context, path, reused):
        try:
            holder = add_dataset_object(context, path, name=self._name())
        except LodFormatError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        dataset = molod_scene.open_dataset(path)
        external_data.keep_source(holder.molod, dataset, self._job.source,
                                  self.pdb_id.strip().upper())
        verb = "reused" if reused else (
            "built" if self._job.scheduler is None else f"built on Dask {self._job.scheduler}")
        self.report({"INFO"}, f"molod: {holder.name}: {dataset.points_total:,} atoms in "
                              f"{dataset.pages_said()} ({verb} {path})")
        return {"FINISHED"}

    def _parameters(self):
        return import_job.BuildParameters(self.assembly.strip(), self.max_atoms_per_page,
                                          self.method, self.altloc, self.instanced)

    def _name(self):
        stem = self.pdb_id.strip().upper() or structure_stem(self.filepath)
        assembly = self.assembly.strip()
        return f"{stem} assembly {assembly}" if assembly else stem

    def _import_job(self):
        """The import of the chosen file, or of the PDB entry: fetched into the cache's
        ``pdb/`` folder first (off the UI thread, the job's first stage) unless it is there.
        An invalid ID, no online access, or a Dask scheduler or memory limit setting that
        cannot work (:func:`.preferences.build_scheduler`,
        :func:`.preferences.build_memory_limit`) is refused before any request or build."""
        scheduler = preferences.build_scheduler(bpy.context)
        pdb_id, download = self.pdb_id.strip(), None
        if not pdb_id:
            if not os.path.isfile(self.filepath):
                raise InputError(f"{self.filepath or 'no file chosen'}: no such file")
            source = Path(self.filepath)
        else:
            pdb_id = fetch.check_pdb_id(pdb_id)
            if not bpy.app.online_access:
                raise InputError(f"{pdb_id}: fetching from the PDB needs online access "
                                 "(Preferences > System > Network)")
            source = fetch.fetch_target(self._cache_dir() / "pdb", pdb_id)
        memory_limit = preferences.build_memory_limit(bpy.context, source, self._parameters())
        if pdb_id and (not source.is_file() or source.stat().st_size == 0):
            download = fetch.FetchJob(pdb_id, source, _PDB_URL)
        return import_job.ImportJob(source, self._cache_dir(), self._parameters(),
                                    _PACKAGE_ROOT, PREPROCESS_VERSION, fetch=download,
                                    scheduler=scheduler, memory_limit=memory_limit)

    def _cache_dir(self):
        if self.cache_location == "USER":
            return user_cache_dir()
        if not bpy.data.filepath:
            raise InputError("the .blend is not saved: save it first, or cache in the "
                             "user folder")
        return Path(bpy.path.abspath("//" + COLLECT_FOLDER))


class MOLOD_OT_open_lod(bpy.types.Operator):
    """Add a data set from a ready .lod file"""

    bl_idname = "molod.open_lod"
    bl_label = "Open .lod"
    bl_options = {"REGISTER", "UNDO"}

    filepath: bpy.props.StringProperty(subtype="FILE_PATH", options={"SKIP_SAVE"})
    filter_glob: bpy.props.StringProperty(default="*.lod", options={"HIDDEN"})

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        try:
            holder = add_dataset_object(context, self.filepath)
        except LodFormatError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        external_data.keep_source(holder.molod, molod_scene.open_dataset(self.filepath))
        self.report({"INFO"}, f"molod: added {holder.name}")
        return {"FINISHED"}


class MOLOD_OT_collect_lod_files(bpy.types.Operator):
    """Copy the .lod file of every data set of this .blend into molod_cache/ beside it (each
    file once) and refer to it there by a relative (//) path, so that the .blend's folder
    can go to another machine or a render farm; files inside its folder already only get
    relative paths, missing ones are named and left, linked data sets are left to their own
    .blend"""

    bl_idname = "molod.collect_lod_files"
    bl_label = "Collect molod .lod Files"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if bpy.data.filepath:
            return True
        cls.poll_message_set("Save the .blend first: the files are collected beside it")
        return False

    def execute(self, context):
        level, line = external_data.collect(os.path.dirname(os.path.abspath(
            bpy.data.filepath)))
        self.report({level}, line)
        return {"FINISHED"}


class MOLOD_OT_rebuild_lod(_BuildingOperator, bpy.types.Operator):
    """Build the active data set's .lod file again, as its import did: from the structure
    file it keeps (fetched again for a PDB ID whose file is gone), with the same parameters,
    into the same place (this user's cache where that place is another user's), then draw
    it again; refused where the structure file is missing or is not the file it was built
    from"""

    bl_idname = "molod.rebuild_lod"
    bl_label = "Rebuild .lod"
    bl_options = {"UNDO"}
    doing = "rebuild"

    poll = classmethod(_active_data_set)

    def execute(self, context):
        try:
            self._job = self._rebuild_job(context.active_object)
        except InputError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        return self._run(context)

    def _rebuild_job(self, obj):
        """The :class:`~..core.import_job.ImportJob` that makes `obj`'s file again; refused
        (InputError) where nothing is kept to make it from."""
        lod, source = Path(external_data.lod_file(obj)), obj.molod.source
        self._lod = lod
        if not source.kept:
            raise InputError(f"cannot rebuild {lod}: the data set keeps no structure file to "
                             "build it from (it was added before molod kept one); import "
                             "the structure again")
        structure, download = external_data.source_file(obj), None
        if structure is None or not os.path.isfile(structure):
            if not source.pdb_id:
                raise InputError(f"cannot rebuild {lod}: its structure file {structure} is "
                                 "missing; point the data set's Structure file at a copy")
            if not bpy.app.online_access:
                raise InputError(f"cannot rebuild {lod}: its structure file {structure} is "
                                 f"missing, and fetching {source.pdb_id} from the PDB again "
                                 "needs online access (Preferences > System > Network)")
            fetched = user_cache_dir() / "pdb"
            structure = _writable_place(structure or fetch.fetch_target(fetched, source.pdb_id),
                                        fetched)
            download = fetch.FetchJob(source.pdb_id, structure, _PDB_URL)
        output = _writable_place(lod, user_cache_dir())
        if external_data.library_of(obj) is not None and (
                output != lod or download is not None):
            library = external_data.library_of(obj).filepath
            raise InputError(f"cannot rebuild {lod}: the data set is linked from {library}, "
                             "whose paths cannot change here; rebuild it in that .blend")
        self._structure, self._output = Path(structure), output
        self._names = [o.name for o in external_data.data_sets_by_file().get(str(lod), [obj])]
        parameters = source.parameters()
        return import_job.ImportJob(
            structure, output.parent, parameters, _PACKAGE_ROOT, PREPROCESS_VERSION,
            fetch=download, scheduler=preferences.build_scheduler(bpy.context),
            memory_limit=preferences.build_memory_limit(bpy.context, structure, parameters),
            output=output, sha256=source.sha256)

    def _failed(self, error):
        return f"cannot rebuild {self._lod}: {error}"

    def _done(self, context):
        try:
            dataset = molod_scene.open_dataset(self._output)
        except LodFormatError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        stored_lod = external_data.stored_path(self._output)
        stored_structure = external_data.stored_path(self._structure)
        for name in self._names:
            obj = bpy.data.objects.get(name)
            if obj is None or external_data.library_of(obj) is not None:
                continue
            if Path(external_data.lod_file(obj)) != self._output:  # another user's place
                obj.molod.lod_path = stored_lod
            if external_data.source_file(obj) != str(self._structure):  # fetched anew
                obj.molod.source.path = stored_structure
        for window in context.window_manager.windows:
            for area in window.screen.areas:
                if area.type == "VIEW_3D":
                    area.tag_redraw()
        self.report({"INFO"}, f"molod: rebuilt {self._output} from {self._structure} "
                              f"({dataset.points_total:,} atoms in {dataset.pages_said()}) "
                              f"for {', '.join(self._names)}")
        return {"FINISHED"}


def _writable_place(path, folder):
    """`path` where a file can be written there (its folder exists or can be made, and is
    writable), else the same name in `folder`: a .blend from another machine names that
    user's cache."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if os.access(path.parent, os.W_OK):
            return path
    except OSError:
        pass
    return Path(folder) / path.name


class MOLOD_OT_realize(bpy.types.Operator):
    """Turn what the scene camera needs into geometry for Cycles and EEVEE: a point cloud
    (mesh + Geometry Nodes) with radius and colour, instances of each prototype's points for
    an instanced .lod, or for the surface style a mesh of the same Gaussian surface with
    vertex colours"""

    bl_idname = "molod.realize"
    bl_label = "Realize for Cycles/EEVEE"
    bl_options = {"REGISTER", "UNDO"}

    frames: bpy.props.EnumProperty(
        name="For", default="RANGE",
        items=[("RANGE", "Frame range", "What the scene camera needs at any frame of the scene's "
                                        "range, each part at the finest level any frame "
                                        "needs: complete in every frame of an animation"),
               ("CURRENT", "Current frame", "What the scene camera needs at the current frame "
                                            "only: fewer points, for a still")])

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return (obj is not None and bool(obj.molod.lod_path)
                and context.scene.camera is not None)

    def execute(self, context):
        scene, source = context.scene, context.active_object
        scale = scene.render.resolution_percentage / 100
        size = (int(scene.render.resolution_x * scale), int(scene.render.resolution_y * scale))
        if self.frames == "RANGE":
            frames = range(scene.frame_start, scene.frame_end + 1, max(scene.frame_step, 1))
            said = f"frames {scene.frame_start}–{scene.frame_end}"
        else:
            frames = [scene.frame_current]
            said = f"frame {scene.frame_current}"
        item, views = _item_and_views(context, source, frames, size)
        if item is None:
            try:
                molod_scene.open_dataset(source.molod.lod_path)
            except LodFormatError as error:
                self.report({"ERROR"}, str(error))
                return {"CANCELLED"}
            self.report({"ERROR"}, f"{source.name} is hidden: nothing to realize")
            return {"CANCELLED"}
        offset = np.array(source.molod.origin_offset, np.float32)
        name = f"{source.name} (realized)"
        started = time.perf_counter()
        try:
            target, what = BLENDER_STYLES[item.style].realize(context, item, views, size[1],
                                                              name, offset, source.molod)
        except LodFormatError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        # a child at the data set's origin: it follows the data set as it moves
        target.parent = source
        target.matrix_parent_inverse.identity()
        target.matrix_basis.identity()
        target["molod_realized_for"] = said
        # what a render of another frame checks (handlers: a farm's workers render the
        # geometry saved in the .blend, whatever frame range each is given)
        target[REALIZED_FRAMES] = [frames[0], frames[-1]]
        context.view_layer.update()  # its world matrix now, not at the next redraw
        self.report({"INFO"}, f"molod: {target.name}: {what} for the scene camera at {said} "
                              f"(of {item.dataset.points_total:,} atoms), "
                              f"{time.perf_counter() - started:.1f} s")
        return {"FINISHED"}


class MOLOD_OT_camera_frame_selected(bpy.types.Operator):
    """Move the scene camera, keeping its direction, until the selected data sets' boxes fill
    its view (at the render's size and pixel aspect, by its sensor fit and lens shift), and set
    its clip range to hold them; a scene without a camera gets one, looking the way the view
    does"""

    bl_idname = "molod.camera_frame_selected"
    bl_label = "Frame Selected Data Sets with Camera"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if any(obj.molod.lod_path for obj in context.selected_objects):
            return True
        cls.poll_message_set("Select a data set (an Empty with a .lod)")
        return False

    def execute(self, context):
        scene = context.scene
        holders = [obj for obj in context.selected_objects if obj.molod.lod_path]
        try:
            points = np.concatenate([framing.box_points(*molod_scene.dataset_box(obj))
                                     for obj in holders])
        except LodFormatError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        camera, added = scene.camera, scene.camera is None
        if added:
            camera = _new_camera(context)
        kind = camera.data.type if camera.type == "CAMERA" else None
        if kind not in ("PERSP", "ORTHO"):
            what = f"a {kind.lower()} camera" if kind else f"an object of type {camera.type}"
            self.report({"ERROR"}, f"the scene camera {camera.name} is {what}: only a "
                                   "perspective or orthographic camera can frame data sets")
            return {"CANCELLED"}
        depsgraph = context.evaluated_depsgraph_get()
        render = scene.render
        percent = render.resolution_percentage / 100
        projection = np.array(camera.evaluated_get(depsgraph).calc_matrix_camera(
            depsgraph, x=max(int(render.resolution_x * percent), 1),
            y=max(int(render.resolution_y * percent), 1), scale_x=render.pixel_aspect_x,
            scale_y=render.pixel_aspect_y))
        fit = framing.frame_points(points, np.array(camera.matrix_world.to_3x3().normalized()),
                                   projection)
        matrix = camera.matrix_world.copy()
        matrix.translation = fit.location.tolist()
        camera.matrix_world = matrix
        if kind == "ORTHO":
            camera.data.ortho_scale *= fit.scale
        camera.data.clip_start, camera.data.clip_end = fit.clip_start, fit.clip_end
        names = ", ".join(obj.name for obj in holders)
        added_note = " (added: the scene had no camera)" if added else ""
        self.report({"INFO"}, f"molod: {camera.name}{added_note} frames {names}")
        return {"FINISHED"}


class MOLOD_OT_place_lattice(bpy.types.Operator):
    """Place copies of the active data set in a lattice of N × N × N, spaced by its size:
    Empties of the same .lod, which share its pages on the GPU and are culled and drawn at
    their own levels of detail, copy by copy"""

    bl_idname = "molod.place_lattice"
    bl_label = "Place Copies in a Lattice"
    bl_options = {"REGISTER", "UNDO"}

    count: bpy.props.IntProperty(
        name="Copies per axis", default=2, min=1, max=placement.MAX_GRID,
        description="Copies along each axis; the lattice holds this number cubed, the data "
                    "set itself at its first corner")

    poll = classmethod(_active_data_set)

    def execute(self, context):
        source = context.active_object
        try:
            dataset = molod_scene.open_dataset(source.molod.lod_path)
        except LodFormatError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        bounds = dataset.metadata["bounds"]
        copies = molod_scene.place_lattice(source, self.count, bounds["min"], bounds["max"])
        atoms = dataset.points_total * (len(copies) + 1)
        self.report({"INFO"}, f"molod: placed {len(copies):,} copies of {source.name}: "
                              f"{len(copies) + 1:,} in all, {atoms:,} atoms")
        return {"FINISHED"}


def _new_camera(context):
    """The scene camera of a scene without one: looking the way the 3D view looks, or as
    Blender's default camera does outside a 3D view."""
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    (context.collection or context.scene.collection).objects.link(camera)
    region = getattr(context, "region_data", None)
    if region is not None and hasattr(region, "view_rotation"):
        camera.rotation_euler = region.view_rotation.to_euler()
    else:
        camera.rotation_euler = (1.1093, 0.0, 0.8149)  # the default scene's camera
    context.scene.camera = camera
    context.view_layer.update()
    return camera


def _item_and_views(context, source, frames, size):
    """The draw item of data set `source` and its model-view and projection at each of
    `frames` (the scene camera's, at the render `size`); the scene is left at its current
    frame. The item is None when `source` is not drawn (hidden)."""
    scene = context.scene
    current = scene.frame_current, scene.frame_subframe
    item, views = None, []
    try:
        for frame in frames:
            if frame != scene.frame_current:
                scene.frame_set(frame)
            depsgraph = context.evaluated_depsgraph_get()
            view, projection = molod_scene.camera_matrices(depsgraph, *size)
            found = next((i for i in molod_scene.scene_items(depsgraph, lambda m: None)
                          if i.name == source.name), None)
            if found is None:
                continue
            item = item or found
            views.append((view @ np.asarray(found.model_matrix, np.float64), projection))
    finally:
        if (scene.frame_current, scene.frame_subframe) != current:
            scene.frame_set(current[0], subframe=current[1])
    return item, views


CLASSES = (MOLOD_OT_import_structure, MOLOD_OT_open_lod, MOLOD_OT_collect_lod_files,
           MOLOD_OT_rebuild_lod, MOLOD_OT_realize, MOLOD_OT_camera_frame_selected,
           MOLOD_OT_place_lattice)

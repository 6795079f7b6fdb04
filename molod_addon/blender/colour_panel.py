"""
The colour of a data set in the sidebar (the body of :class:`.ui.MOLOD_PT_colour`): what a
coarse point's colour means, and its chains (grouped by the deposited chain id) to show,
hide and recolour; the chain groups kept in step with the object's ``.lod``, and the
:class:`~..core.colouring.ChainStyle` the renderer draws them with (:func:`.scene.chain_style`,
made with the scene's draw items: the scene imports nothing of this module).
"""

import bpy
import numpy as np

from . import scene as molod_scene
from .scene import chain_style  # (exported with the groups it reads)
from ..core import palette
from ..core.colouring import coarse_meaning
from ..core.errors import LodFormatError

__all__ = ["CLASSES", "sync_chain_groups", "chain_style", "colour_lines", "draw_colour"]


def sync_chain_groups(settings):
    """
    List the chain groups of the data set's ``.lod`` in `settings.chain_groups`, in the
    file's order, keeping show, own colour and colour of every group it still has; new ones
    are shown, in the scheme's colours, with the Chain scheme's colour of their first chain
    ready for Own colour. Nothing changes when the list is already the file's or the file
    cannot be read (the sidebar says why).
    """
    if not settings.lod_path:
        return
    try:
        dataset = molod_scene.open_dataset(settings.lod_path)
    except LodFormatError:
        return
    names, group, copies = dataset.chain_groups
    if dataset.ensemble:  # an ingredient's copies, not its chains'
        copies = dataset.ingredients[1]
    groups = settings.chain_groups
    if [g.name for g in groups] == list(names):
        for entry, count in zip(groups, copies.tolist()):
            if entry.copies != count:
                entry.copies = count
        return
    kept = {g.name: (g.show, g.use_colour, tuple(g.colour)) for g in groups}
    first_chain = np.zeros(len(names), np.int64)
    first_chain[group[::-1]] = np.arange(len(group))[::-1]  # the first chain of each group
    default = palette.unpack_srgb8(palette.chain_colours(first_chain)) / 255
    groups.clear()
    for index, (name, count) in enumerate(zip(names, copies.tolist())):
        entry = groups.add()
        entry.name = name
        entry.copies = count
        show, use_colour, colour = kept.get(name, (True, False, tuple(default[index])))
        entry.show, entry.use_colour = show, use_colour
        entry["colour"] = colour  # as an ID property: no update, which would redraw
    settings.chain_group_index = min(settings.chain_group_index, max(len(groups) - 1, 0))


def colour_lines(settings, dataset):
    """
    What the Colour panel says under the scheme and rule, as (text, icon) lines: why a
    scheme cannot be drawn, the B-factor scale, what a coarse point's colour means and how
    many chains are hidden.
    """
    lines = []
    scheme = settings.colour_scheme
    missing = dataset.missing_for(scheme)
    if missing:
        first, _, second = missing.partition(": ")
        lines.append((first + (":" if second else ""), "INFO"))
        if second:
            lines.append((second[0].upper() + second[1:] + ".", "BLANK1"))
        lines.append(("Drawn by element meanwhile", "BLANK1"))
        scheme = "ELEMENT"
    elif scheme == "BFACTOR":
        low, high = dataset.bfactor_range
        lines.append((f"Blue {low:,.1f} → white → red {high:,.1f} Å²", "COLOR"))
        lines.append(("(the 5th to 95th percentile)", "BLANK1"))
    lines.append(("A coarse point shows", "INFO"))
    lines.append((coarse_meaning(scheme, settings.coarse_colour), "BLANK1"))
    hidden = sum(not g.show for g in settings.chain_groups)
    if hidden:
        copies = sum(g.copies for g in settings.chain_groups if not g.show)
        what, each = (("ingredients", "cop{}".format("y" if copies == 1 else "ies"))
                      if dataset.ensemble else
                      ("chain groups", "chain" if copies == 1 else "chains"))
        lines.append((f"{hidden} of {len(settings.chain_groups)} {what} hidden", "HIDE_ON"))
        lines.append((f"({copies:,} {each})", "BLANK1"))
    return lines


class MOLOD_UL_chain_groups(bpy.types.UIList):
    """A data set's chain groups: shown or not, name and copies, own colour."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_property,
                  index=0, flt_flag=0):
        row = layout.row(align=True)
        row.prop(item, "show", text="", emboss=False,
                 icon="HIDE_OFF" if item.show else "HIDE_ON")
        label = item.name if item.copies <= 1 else f"{item.name}  ×{item.copies:,}"
        row.label(text=label)
        row.prop(item, "use_colour", text="")
        swatch = row.row(align=True)
        swatch.active = item.use_colour
        swatch.prop(item, "colour", text="")


class MOLOD_OT_chain_visibility(bpy.types.Operator):
    """Show or hide chain groups of the active data set at once"""

    bl_idname = "molod.chain_visibility"
    bl_label = "Chain Visibility"
    bl_options = {"REGISTER", "UNDO"}

    action: bpy.props.EnumProperty(
        name="Action", items=[
            ("SHOW_ALL", "Show All", "Show every chain"),
            ("ISOLATE", "Show Only Active", "Show the active chain group alone"),
            ("INVERT", "Invert", "Hide what is shown and show what is hidden"),
            ("SCHEME_COLOURS", "Scheme Colours", "Turn every own colour off: every chain "
                                                 "in the colour scheme's colours")])

    @classmethod
    def description(cls, context, properties):
        items = cls.bl_rna.properties["action"].enum_items
        return items[properties.action].description

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and bool(obj.molod.lod_path) and len(obj.molod.chain_groups)

    def execute(self, context):
        settings = context.active_object.molod
        for index, group in enumerate(settings.chain_groups):
            if self.action == "SHOW_ALL":
                group.show = True
            elif self.action == "ISOLATE":
                group.show = index == settings.chain_group_index
            elif self.action == "INVERT":
                group.show = not group.show
            else:
                group.use_colour = False
        return {"FINISHED"}


class MOLOD_OT_chain_groups_sync(bpy.types.Operator):
    """List the chains of the active data set's .lod (a data set saved before chains were
    listed has none)"""

    bl_idname = "molod.chain_groups_sync"
    bl_label = "List Chains"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and bool(obj.molod.lod_path)

    def execute(self, context):
        sync_chain_groups(context.active_object.molod)
        return {"FINISHED"}


def draw_colour(layout, settings):
    """The Colour subpanel's body below its two choices (:class:`.ui.MOLOD_PT_colour`): what
    the colours mean, and the chain groups."""
    try:
        dataset = molod_scene.open_dataset(settings.lod_path)
    except LodFormatError:
        return  # the data set's panel says why
    column = layout.column(align=True)
    for text, icon in colour_lines(settings, dataset):
        column.label(text=text, icon=icon)
    groups = settings.chain_groups
    if not len(groups):
        layout.operator(MOLOD_OT_chain_groups_sync.bl_idname, icon="FILE_REFRESH")
        return
    layout.label(text=_groups_heading(groups, dataset))
    layout.template_list("MOLOD_UL_chain_groups", "", settings, "chain_groups", settings,
                         "chain_group_index", rows=4)
    if dataset.ensemble and settings.chain_group_index < len(groups):
        names, copies, atoms = dataset.ingredients
        index = settings.chain_group_index
        layout.label(text=f"{names[index]}: {copies[index]:,} × "
                          f"{atoms[index] // max(copies[index], 1):,} atoms")
    row = layout.row(align=True)
    for action, icon in (("SHOW_ALL", "HIDE_OFF"), ("ISOLATE", "SOLO_ON"),
                         ("INVERT", "ARROW_LEFTRIGHT"), ("SCHEME_COLOURS", "LOOP_BACK")):
        row.operator(MOLOD_OT_chain_visibility.bl_idname, text="", icon=icon).action = action


def _groups_heading(groups, dataset):
    """The line above the list: its chains, or an ensemble's ingredients and copies."""
    copies = sum(g.copies for g in groups)
    if dataset.ensemble:
        return f"Ingredients: {len(groups):,}, {copies:,} copies"
    return (f"Chains: {len(groups):,}" if copies == len(groups) else
            f"Chains: {copies:,} in {len(groups):,} groups")


#: Registered before the panels (:data:`.ui.CLASSES`).
CLASSES = (MOLOD_UL_chain_groups, MOLOD_OT_chain_visibility, MOLOD_OT_chain_groups_sync)

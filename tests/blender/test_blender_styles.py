"""The Blender side of the render styles in the bpy wheel: every style of core/styles.py has
its Realize builder, the Style choice lists the styles' records in their order (a .blend
stores the position), and the sidebar shows a style's own settings (those the settings table
says belong to it) and frame statistics under it alone."""

from types import SimpleNamespace

from blender_scene import Scene, atoms_lod

from molod_addon.core.frame import FRAME_KEYS, FrameStats
from molod_addon.core.styles import STYLES


def test_every_style_has_a_realize_builder_and_the_style_choice_lists_the_records():
    import bpy

    from molod_addon.blender.styles import BLENDER_STYLES

    Scene()
    assert list(BLENDER_STYLES) == list(STYLES)
    settings = bpy.types.Object.bl_rna.properties["molod"].fixed_type
    for side in BLENDER_STYLES.values():
        assert callable(side.realize) and callable(side.statistics)
    choice = settings.properties["style"]
    assert [(item.identifier, item.name, item.description) for item in choice.enum_items] == [
        (style.name, style.label, style.description) for style in STYLES.values()]
    assert choice.default == "SPHERES"


class _Layout:
    """What a panel draws, as ("prop", name) and ("label", text, icon) entries."""

    def __init__(self, drawn):
        self.drawn = drawn

    def row(self, align=False):
        return self

    def column(self, align=False):
        return self

    def label(self, text="", icon="NONE"):
        self.drawn.append(("label", text, icon))

    def prop(self, data, name, text=None, slider=False):
        assert name in data.bl_rna.properties, name
        self.drawn.append(("prop", name))

    def operator(self, idname, text="", icon="NONE"):
        return SimpleNamespace()


def test_the_sidebar_shows_a_styles_own_settings_and_statistics_under_it_alone(tmp_path):
    from molod_addon.blender import ui, viewport

    scene = Scene()
    holder = scene.add(atoms_lod(tmp_path / "one.lod", [[0.0, 0.0, 0.0]]))
    # the last frame as the viewport keeps it: the item's and the frame's own keys
    frame = FrameStats(surface_entries=12_345, surface_max_list=7, surface_overflow=2_000)
    viewport.last_stats[holder.name] = dict(
        FrameStats(points_total=1, pages_total=1).as_dict(),
        **{key: getattr(frame, key) for key in FRAME_KEYS})
    context = SimpleNamespace(active_object=holder, region_data=None)
    drawn = {}
    try:
        for style in STYLES:
            holder.molod.style = style
            drawn[style] = []
            for panel in (ui.MOLOD_PT_level_of_detail, ui.MOLOD_PT_statistics):
                panel.draw(SimpleNamespace(layout=_Layout(drawn[style])), context)
    finally:
        viewport.last_stats.pop(holder.name)
    spheres, surface = drawn["SPHERES"], drawn["SURFACE"]
    after_style = surface.index(("prop", "style")) + 1
    assert surface[after_style:after_style + 2] == [("prop", "sharpness"),
                                                    ("prop", "mesh_spacing")]
    surface_lines = [("label", "Surface: 12,345 entries", "NONE"),
                     ("label", "    longest list 7", "NONE"),
                     ("label", "2,000 entries over", "INFO"),
                     ("label", "the GPU budget left out", "BLANK1")]
    assert all(line in surface for line in surface_lines)
    # the spheres draw the same less the surface's own lines
    assert spheres == [entry for entry in surface if entry not in (
        ("prop", "sharpness"), ("prop", "mesh_spacing"), *surface_lines)]

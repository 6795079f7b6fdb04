"""The Colour panel's settings in the bpy wheel: chain groups listed from the .lod (an
assembly's copies grouped by the deposited chain, an ensemble's by ingredient), kept in a saved .blend with the scheme,
the coarse rule and each group's visibility and colour, listed again for a file that lost
them; and what the panel says a coarse point's colour means."""

from types import SimpleNamespace

import numpy as np
import pytest

from blender_scene import Scene, atoms_lod


def test_chain_groups_and_colour_settings_are_kept_in_the_blend(lod_1f2n, tmp_path):
    import bpy

    Scene()
    bpy.ops.molod.open_lod(filepath=str(lod_1f2n))
    holder = bpy.context.active_object
    name, settings = holder.name, holder.molod
    # 1f2n assembly 1: 180 chains, 60 copies each of A, B and C
    assert [(g.name, g.copies, g.show, g.use_colour) for g in settings.chain_groups] == [
        ("A", 60, True, False), ("B", 60, True, False), ("C", 60, True, False)]
    settings.colour_scheme = "CHAIN"
    settings.coarse_colour = "MAJORITY"
    settings.chain_groups["B"].show = False
    settings.chain_groups["C"].use_colour = True
    settings.chain_groups["C"].colour = (0.2, 0.4, 0.6)
    settings.chain_group_index = 2
    blend = tmp_path / "colours.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))

    bpy.ops.wm.open_mainfile(filepath=str(blend))
    settings = bpy.data.objects[name].molod
    assert (settings.colour_scheme, settings.coarse_colour, settings.chain_group_index) == (
        "CHAIN", "MAJORITY", 2)
    assert [(g.name, g.show, g.use_colour) for g in settings.chain_groups] == [
        ("A", True, False), ("B", False, False), ("C", True, True)]
    assert np.allclose(tuple(settings.chain_groups["C"].colour), (0.2, 0.4, 0.6), atol=1e-6)

    from molod_addon.blender.colour_panel import chain_style

    style = chain_style(settings)
    assert style.hidden == frozenset({"B"}) and style.colours == (("C", (51, 102, 153)),)


def test_a_data_set_saved_without_chain_groups_lists_them_on_load(tmp_path):
    import bpy

    Scene()
    path = atoms_lod(tmp_path / "one.lod", [[0, 0, 0]])
    bpy.ops.molod.open_lod(filepath=str(path))
    holder = bpy.context.active_object
    name = holder.name
    holder.molod.chain_groups.clear()  # as a .blend saved before chains were listed
    blend = tmp_path / "old.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    assert [g.name for g in bpy.data.objects[name].molod.chain_groups] == ["A"]


def test_the_panel_says_what_a_coarse_point_means_and_why_a_scheme_is_missing(tmp_path):
    import bpy

    from molod_addon.blender import scene as molod_scene
    from molod_addon.blender.colour_panel import colour_lines

    Scene()
    path = atoms_lod(tmp_path / "atoms.lod", [[0, 0, 0], [0, 0, 5]])
    bpy.ops.molod.open_lod(filepath=str(path))
    settings = bpy.context.active_object.molod
    dataset = molod_scene.open_dataset(settings.lod_path)
    # a fresh data set is coloured by chain
    assert [text for text, _ in colour_lines(settings, dataset)] == [
        "A coarse point shows", "the mean chain colour of its atoms"]
    settings.coarse_colour = "MAJORITY"
    settings.colour_scheme = "BFACTOR"  # the file's atoms came from a script: no B-factors
    assert [text for text, _ in colour_lines(settings, dataset)] == [
        "This .lod has no B-factors (its atoms were not read from a structure file)",
        "Drawn by element meanwhile", "A coarse point shows",
        "the element most of its atoms have"]
    settings.chain_groups["A"].show = False
    assert colour_lines(settings, dataset)[-2:] == [("1 of 1 chain groups hidden", "HIDE_ON"),
                                                   ("(1 chain)", "BLANK1")]


class _Layout:
    """A stand-in for a panel's layout that checks what is drawn: every property exists on
    its data, every icon is Blender's, every operator is registered."""

    def __init__(self, drawn):
        self.drawn = drawn
        self.active = True

    def row(self, align=False):
        return self

    column = row

    def label(self, text="", icon="NONE"):
        import bpy

        assert icon in bpy.types.UILayout.bl_rna.functions["prop"].parameters["icon"].enum_items
        self.drawn.append(("label", text))

    def prop(self, data, name, text=None, icon="NONE", emboss=True):
        assert name in data.bl_rna.properties, name
        self.label(icon=icon)
        self.drawn.append(("prop", name))

    def operator(self, idname, text="", icon="NONE"):
        import bpy

        category, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, category), name), idname
        self.label(icon=icon)
        self.drawn.append(("operator", idname))
        return self

    def template_list(self, list_type, list_id, data, name, active_data, active_name, rows=5):
        import bpy

        assert hasattr(bpy.types, list_type) and name in data.bl_rna.properties
        self.drawn.append(("list", name))


def test_the_colour_panel_and_its_chain_list_draw_what_exists(lod_1f2n):
    import bpy

    from molod_addon.blender import colour_panel, ui

    Scene()
    bpy.ops.molod.open_lod(filepath=str(lod_1f2n))
    obj = bpy.context.active_object
    drawn = []
    context = SimpleNamespace(active_object=obj)
    for scheme in ("ELEMENT", "BFACTOR"):
        obj.molod.colour_scheme = scheme
        ui.MOLOD_PT_colour.draw(SimpleNamespace(layout=_Layout(drawn)), context)
    assert ("list", "chain_groups") in drawn
    assert ("label", "Chains: 180 in 3 groups") in drawn
    assert any(kind == "label" and text.startswith("Blue ") and text.endswith(" Å²")
               for kind, text in drawn)  # the B-factor scale
    row = _Layout(drawn)
    for group in obj.molod.chain_groups:
        colour_panel.MOLOD_UL_chain_groups.draw_item(None, context, row, obj.molod, group,
                                                     0, obj.molod, "chain_group_index")
    assert ("label", "A  ×60") in drawn
    assert bpy.ops.molod.chain_visibility.poll()


@pytest.mark.slow  # the virion's build
def test_an_ensemble_lists_its_ingredients_with_copies_and_atoms(lod_virion):
    import bpy

    from molod_addon.blender import colour_panel, ui
    from molod_addon.blender.scene import open_dataset

    from conftest import INGREDIENTS

    Scene()
    bpy.ops.molod.open_lod(filepath=str(lod_virion))
    obj = bpy.context.active_object
    assert [(g.name, g.copies) for g in obj.molod.chain_groups] == [
        (name, copies) for name, _, _, copies in INGREDIENTS]
    obj.molod.colour_scheme = "INGREDIENT"
    obj.molod.chain_group_index = 3  # S
    drawn = []
    ui.MOLOD_PT_colour.draw(SimpleNamespace(layout=_Layout(drawn)),
                            SimpleNamespace(active_object=obj))
    assert ("label", "Ingredients: 8, 696 copies") in drawn
    assert ("label", "S: 30 × 85,354 atoms") in drawn
    assert ("label", "the mean ingredient colour of its atoms") in drawn
    obj.molod.chain_groups["S"].show = False
    assert colour_panel.colour_lines(obj.molod, open_dataset(obj.molod.lod_path))[-2:] == [
        ("1 of 8 ingredients hidden", "HIDE_ON"), ("(30 copies)", "BLANK1")]

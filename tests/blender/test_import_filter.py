"""The import dialog's file filter comes from the one table of structure formats
(preprocess.formats.FORMATS): every ending it reads, and .gz for each of them gzipped."""

from blender_scene import Scene

from preprocess.formats import FORMATS


def test_the_import_dialog_shows_every_ending_of_a_structure_format():
    import bpy

    Scene()
    rna = bpy.ops.molod.import_structure.get_rna_type()
    glob = rna.properties["filter_glob"].default
    assert glob == "*.pdb;*.ent;*.cif;*.mmcif;*.bcif;*.gz"
    assert glob.split(";") == [f"*{ending}" for ending in FORMATS] + ["*.gz"]

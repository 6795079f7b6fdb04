"""
molod's preprocessing: structure files in, memory-mapped ``.lod`` files out.

Pure Python, numpy, biotite and fastcluster; nothing here imports ``bpy``, so the same code
runs from the command line (``python -m preprocess``), from scripts and inside Blender.
The universal length unit is Å.
"""

# 0.5: the visibility of each atom (what a coarse point's mean colour counts it by) and each
#      page's mean displacement per level (what Auto counts), optional sections;
# 0.4: assemblies stored as instances (.lod version 2; --flatten for version 1); bounds of
#      the atoms' spheres;
# 0.3: coarse radii R³ = Σr³ by default (--radius-rule, was thesis eq. 3.2);
# 0.2: residue names, entities and B-factors in the .lod
__version__ = "0.5.0"

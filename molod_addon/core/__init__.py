"""
The pure logic of the add-on: numpy only, no ``bpy``, ``gpu`` or ``mathutils``.

A ``.lod`` as the renderer sees it (:mod:`.dataset`), culling (:mod:`.frustum`,
:mod:`.occlusion`), the choice of levels (:mod:`.lod`, :mod:`.selection`), the LRU page cache
(:mod:`.page_cache`), colours (:mod:`.palette`), the frame plan and its statistics
(:mod:`.frame`), the points Realize makes (:mod:`.realize`), the preprocessing child process
(:mod:`.import_job`), fetching from the PDB (:mod:`.fetch`), framing with a camera
(:mod:`.framing`) and units (:mod:`.units`). Everything here is unit-tested without Blender.
"""

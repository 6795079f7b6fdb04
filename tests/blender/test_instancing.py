"""Blender's own instancing of a data set's Empty, rendered by the MOLOD engine in the bpy
wheel: collection instances of a collection kept out of the view layer, Geometry Nodes
instances on points, particle instances and linked duplicates. Each instance is a copy
drawn where Blender places it, and the 3D views draw them too."""

import numpy as np

from blender_scene import Scene, atoms_lod, camera_at, perspective

SIZE = (160, 120)
#: A cube of 5 × 5 × 5 carbon atoms 1.5 Å apart around the origin (the Empties' scale is 1:
#: one Blender unit is one Å here).
BLOB = np.stack(np.meshgrid(*[np.arange(5) * 1.5 - 3.0] * 3, indexing="ij"), -1).reshape(-1, 3)
#: Where the copies go (Å, in the plane z = 0 the camera looks down on).
PLACES = [(-14.0, 0.0, 0.0), (0.0, 8.0, 0.0), (14.0, -6.0, 0.0)]
VIEW = camera_at(60.0)
PROJECTION = perspective(np.radians(40), SIZE[0] / SIZE[1], 1.0, 200.0)


def _source(scene, tmp_path):
    """The data set's Empty in a collection of its own, which the view layer excludes (as
    one keeps a collection that is instanced elsewhere): not drawn itself."""
    import bpy

    collection = bpy.data.collections.new("blob")
    scene.scene.collection.children.link(collection)
    holder = bpy.data.objects.new("blob", None)
    collection.objects.link(holder)
    holder.molod.lod_path = str(atoms_lod(tmp_path / "blob.lod", BLOB))
    scene.scene.view_layers[0].layer_collection.children["blob"].exclude = True
    return collection, holder


def _collection_instances(scene, collection):
    """An Empty instancing `collection` at each of :data:`PLACES`; the Empties."""
    import bpy

    instancers = []
    for index, place in enumerate(PLACES):
        instancer = bpy.data.objects.new(f"virion {index}", None)
        instancer.instance_type = "COLLECTION"
        instancer.instance_collection = collection
        instancer.location = place
        scene.scene.collection.objects.link(instancer)
        instancers.append(instancer)
    return instancers


def _pixel(place):
    """Where a point (Å) lands in the image: (row from the top, column)."""
    clip = PROJECTION @ VIEW @ np.append(place, 1.0)
    x, y = clip[:2] / clip[3]
    return int((1 - y) / 2 * SIZE[1]), int((x + 1) / 2 * SIZE[0])


def _copies_seen(frame, places):
    """Which of `places` show molecule pixels at their centre, and whether the image is
    empty midway between each pair of them."""
    alpha = frame["colour"][..., 3][::-1]  # bottom-up rows, as the engine keeps them
    at = [alpha[_pixel(p)] > 0 for p in places]
    between = [alpha[_pixel((np.add(a, b)) / 2)] == 0
               for i, a in enumerate(places) for b in places[i + 1:]]
    return at, between


def test_collection_instances_are_each_a_copy_and_the_source_is_not_drawn(tmp_path):
    import bpy

    scene = Scene()
    collection, _ = _source(scene, tmp_path)
    _collection_instances(scene, collection)
    frame = scene.render(VIEW, PROJECTION, SIZE)
    assert frame["stats"]["points_total"] == len(PLACES) * len(BLOB)
    at, between = _copies_seen(frame, PLACES)
    assert all(at) and all(between)


def test_the_3d_views_draw_collection_instances_and_hide_them_with_their_instancer(
        tmp_path):
    import bpy

    from molod_addon.blender.scene import scene_items

    scene = Scene()
    collection, _ = _source(scene, tmp_path)
    instancers = _collection_instances(scene, collection)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    items = scene_items(depsgraph, print, visible=lambda obj: obj.visible_get())
    assert sorted(np.round(item.model_matrix[:3, 3], 3).tolist() for item in items) == (
        sorted(list(p) for p in PLACES))
    instancers[1].hide_set(True)  # the eye in the outliner
    depsgraph = bpy.context.evaluated_depsgraph_get()
    items = scene_items(depsgraph, print, visible=lambda obj: obj.visible_get())
    assert len(items) == len(PLACES) - 1


def test_geometry_nodes_instances_on_points_are_each_a_copy(tmp_path):
    import bpy

    scene = Scene()
    _, holder = _source(scene, tmp_path)
    mesh = bpy.data.meshes.new("places")
    mesh.from_pydata(PLACES, [], [])
    carrier = bpy.data.objects.new("carrier", mesh)
    scene.scene.collection.objects.link(carrier)
    group = bpy.data.node_groups.new("blob on points", "GeometryNodeTree")
    group.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    group.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    inputs, outputs = group.nodes.new("NodeGroupInput"), group.nodes.new("NodeGroupOutput")
    info = group.nodes.new("GeometryNodeObjectInfo")
    info.inputs["Object"].default_value = holder
    info.inputs["As Instance"].default_value = True
    on_points = group.nodes.new("GeometryNodeInstanceOnPoints")
    group.links.new(inputs.outputs["Geometry"], on_points.inputs["Points"])
    group.links.new(info.outputs["Geometry"], on_points.inputs["Instance"])
    group.links.new(on_points.outputs["Instances"], outputs.inputs["Geometry"])
    carrier.modifiers.new("blobs", "NODES").node_group = group
    frame = scene.render(VIEW, PROJECTION, SIZE)
    assert frame["stats"]["points_total"] == len(PLACES) * len(BLOB)
    at, between = _copies_seen(frame, PLACES)
    assert all(at) and all(between)


def test_particle_instances_are_each_a_copy(tmp_path):
    import bpy

    scene = Scene()
    _, holder = _source(scene, tmp_path)
    bpy.ops.mesh.primitive_plane_add(size=30.0)
    emitter = bpy.context.active_object
    emitter.modifiers.new("blobs", "PARTICLE_SYSTEM")
    settings = emitter.particle_systems[0].settings
    settings.type = "HAIR"
    settings.count = 5
    settings.render_type = "OBJECT"
    settings.instance_object = holder
    settings.particle_size = 1.0
    frame = scene.render(VIEW, PROJECTION, SIZE)
    assert frame["stats"]["points_total"] == 5 * len(BLOB)
    places = [np.array(i.matrix_world.translation) for i in
              bpy.context.evaluated_depsgraph_get().object_instances
              if i.is_instance and i.object.original == holder]
    assert len(places) == 5
    alpha = frame["colour"][..., 3][::-1]
    assert all(alpha[_pixel(p)] > 0 for p in places)


def test_a_linked_duplicate_is_a_second_copy_of_the_same_file(tmp_path):
    import bpy

    from molod_addon.blender import scene as molod_scene

    scene = Scene()
    holder = scene.add(atoms_lod(tmp_path / "blob.lod", BLOB), location=PLACES[0])
    for obj in bpy.data.objects:
        obj.select_set(obj == holder)
    bpy.context.view_layer.objects.active = holder
    bpy.ops.object.duplicate_move_linked(TRANSFORM_OT_translate={"value": (28.0, -6.0, 0.0)})
    twin = bpy.context.active_object
    assert twin != holder and tuple(twin.location) == PLACES[2]
    frame = scene.render(VIEW, PROJECTION, SIZE)
    assert frame["stats"]["points_total"] == 2 * len(BLOB)
    at, between = _copies_seen(frame, [PLACES[0], PLACES[2]])
    assert all(at) and all(between)
    # one data set opened for both: the file's pages are held once
    assert len({id(molod_scene.open_dataset(o.molod.lod_path)) for o in (holder, twin)}) == 1

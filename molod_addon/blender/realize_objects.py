"""
The Blender objects Realize makes (:class:`~.operators.MOLOD_OT_realize`), from the plain
arrays of :mod:`..core.realize`: points drawn by Geometry Nodes with their radius and colour,
instances of prototypes' points at their copies, a smooth mesh; and the node groups and the
material they share, made once per .blend. Coordinates are in Å, the realized object's
parent (the data set's Empty) scales them to Blender units. Nothing here knows the render
styles: each style's Realize (:mod:`.styles`) picks what it makes.
"""

import bpy
import numpy as np

from ..core.realize import instance_placements

__all__ = ["points_object", "instanced_object", "surface_object"]


def points_object(context, name, position, radius, colour):
    """A mesh object of vertices with "radius" and "colour" attributes, drawn as points of
    that radius and colour by a Geometry Nodes modifier."""
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(position))
    mesh.vertices.foreach_set("co", position.astype(np.float32).ravel())
    radius_attribute = mesh.attributes.new("radius", "FLOAT", "POINT")
    radius_attribute.data.foreach_set("value", radius.astype(np.float32))
    colour_attribute = mesh.attributes.new("colour", "FLOAT_COLOR", "POINT")
    colour_attribute.data.foreach_set("color", colour.astype(np.float32).ravel())
    mesh.update()
    target = bpy.data.objects.new(name, mesh)
    context.collection.objects.link(target)
    modifier = target.modifiers.new("molod points", "NODES")
    modifier.node_group = _points_node_group()
    return target


def instanced_object(context, name, prototypes, offset):
    """
    An Empty whose children place `prototypes` (:class:`~..core.realize.RealizedPrototype`)
    at their copies: per prototype a mesh of one vertex per copy (at its translation +
    `offset`, Å, with its "rotation" and "scale") whose Geometry Nodes put an instance of the
    prototype's points at each vertex, and as its child the prototype, a points object
    (:func:`points_object`) in the prototype's coordinates, disabled in viewports and
    renders: only its instances are seen, and Blender holds its points once.
    """
    root = bpy.data.objects.new(name, None)
    root.empty_display_size = 10.0  # Å, as its children's coordinates
    context.collection.objects.link(root)
    for prototype in prototypes:
        said = f"page {prototype.stored_page} level {prototype.level}"
        if prototype.colour_class:
            said += f" colours {prototype.colour_class}"
        points = points_object(context, f"{name} {said} prototype", prototype.position,
                                prototype.radius, prototype.colour)
        # the instances still draw it: Object Info reads objects that are not shown
        points.hide_viewport = points.hide_render = True
        copies = _copies_object(context, f"{name} {said}", prototype.transforms, offset, points)
        points.parent, copies.parent = copies, root
    return root


def _copies_object(context, name, transforms, offset, prototype):
    """A mesh object of one vertex per transform (k, 4, 4; prototype -> file, Å), moved by
    `offset` (Å, (3,)), with its rotation ("rotation", a quaternion) and sign ("scale", -1
    for a reflection), whose Geometry Nodes place an instance of `prototype` on each."""
    translation, quaternion, sign = instance_placements(transforms)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(translation))
    mesh.vertices.foreach_set("co", (translation + offset).astype(np.float32).ravel())
    rotation = mesh.attributes.new("rotation", "QUATERNION", "POINT")
    rotation.data.foreach_set("value", quaternion.astype(np.float32).ravel())
    scale = mesh.attributes.new("scale", "FLOAT", "POINT")
    scale.data.foreach_set("value", sign.astype(np.float32))
    mesh.update()
    target = bpy.data.objects.new(name, mesh)
    context.collection.objects.link(target)
    modifier = target.modifiers.new("molod instances", "NODES")
    modifier.node_group = _instances_node_group()
    modifier[modifier.node_group.interface.items_tree["Prototype"].identifier] = prototype
    return target


def _node_group(name, inputs):
    """The Geometry Nodes group `name`, and whether it is new: a new one has a Geometry input,
    then `inputs` ((name, socket type) pairs), a Geometry output and no nodes yet."""
    group = bpy.data.node_groups.get(name)
    if group is not None:
        return group, False
    group = bpy.data.node_groups.new(name, "GeometryNodeTree")
    for socket, kind in [("Geometry", "NodeSocketGeometry"), *inputs]:
        group.interface.new_socket(socket, in_out="INPUT", socket_type=kind)
    group.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    return group, True


def _instances_node_group():
    """Instance on Points of the geometry of the object input "Prototype" as it is stored
    (Object Info, Original: where the prototype's object is does not move its instances),
    turned by the points' "rotation" and scaled by their "scale"."""
    group, new = _node_group("molod instances", [("Prototype", "NodeSocketObject")])
    if not new:
        return group
    nodes, links = group.nodes, group.links
    inputs, outputs = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    info = nodes.new("GeometryNodeObjectInfo")
    info.transform_space = "ORIGINAL"
    instance = nodes.new("GeometryNodeInstanceOnPoints")
    rotation = nodes.new("GeometryNodeInputNamedAttribute")
    rotation.data_type = "QUATERNION"
    rotation.inputs["Name"].default_value = "rotation"
    scale = nodes.new("GeometryNodeInputNamedAttribute")
    scale.data_type = "FLOAT"
    scale.inputs["Name"].default_value = "scale"
    links.new(inputs.outputs["Geometry"], instance.inputs["Points"])
    links.new(inputs.outputs["Prototype"], info.inputs["Object"])
    links.new(info.outputs["Geometry"], instance.inputs["Instance"])
    links.new(rotation.outputs["Attribute"], instance.inputs["Rotation"])
    links.new(scale.outputs["Attribute"], instance.inputs["Scale"])
    links.new(instance.outputs["Instances"], outputs.inputs["Geometry"])
    return group


def surface_object(context, name, vertices, quads, colour):
    """A smooth-shaded mesh object of quads with a "colour" attribute that its material
    reads."""
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", vertices.astype(np.float32).ravel())
    mesh.loops.add(quads.size)
    mesh.loops.foreach_set("vertex_index", quads.astype(np.int32).ravel())
    mesh.polygons.add(len(quads))
    mesh.polygons.foreach_set("loop_start", np.arange(0, quads.size, 4, dtype=np.int32))
    mesh.polygons.foreach_set("use_smooth", np.ones(len(quads), bool))
    colour_attribute = mesh.attributes.new("colour", "FLOAT_COLOR", "POINT")
    colour_attribute.data.foreach_set("color", colour.astype(np.float32).ravel())
    mesh.update()
    mesh.materials.append(_colour_material())
    target = bpy.data.objects.new(name, mesh)
    context.collection.objects.link(target)
    return target


def _points_node_group():
    """Mesh to Points with the "radius" attribute, and a material that reads "colour"."""
    group, new = _node_group("molod points", [])
    if not new:
        return group
    nodes, links = group.nodes, group.links
    inputs, outputs = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    to_points = nodes.new("GeometryNodeMeshToPoints")
    radius = nodes.new("GeometryNodeInputNamedAttribute")
    radius.data_type = "FLOAT"
    radius.inputs["Name"].default_value = "radius"
    material = nodes.new("GeometryNodeSetMaterial")
    material.inputs["Material"].default_value = _colour_material()
    links.new(inputs.outputs[0], to_points.inputs["Mesh"])
    links.new(radius.outputs["Attribute"], to_points.inputs["Radius"])
    links.new(to_points.outputs["Points"], material.inputs["Geometry"])
    links.new(material.outputs["Geometry"], outputs.inputs[0])
    return group


def _colour_material():
    """A Principled BSDF whose base colour is the "colour" attribute."""
    name = "molod colour"
    material = bpy.data.materials.get(name)
    if material is not None:
        return material
    material = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):  # 5.0 materials always use nodes
        material.use_nodes = True
    nodes, links = material.node_tree.nodes, material.node_tree.links
    shader = nodes.get("Principled BSDF")
    attribute = nodes.new("ShaderNodeAttribute")
    attribute.attribute_name = "colour"
    links.new(attribute.outputs["Color"], shader.inputs["Base Color"])
    return material

"""Helpers for tests that render through the MOLOD engine in the bpy wheel (real Blender,
real shaders on Mesa's llvmpipe; no mocks)."""

import json

import numpy as np

from preprocess.build import build_lod_from_atoms
from preprocess.elements import VDW_RADIUS
from preprocess.structure import Atoms


def atoms_lod(path, position, elements=None, max_atoms_per_page=32768):
    """Build a .lod of atoms at `position` (Å, (n, 3)); elements default to carbon."""
    position = np.asarray(position, np.float32).reshape(-1, 3)
    symbols = tuple(sorted(set(elements or ["C"])))
    element = np.array([symbols.index(e) for e in (elements or ["C"] * len(position))],
                       np.uint8)
    radius = np.array([VDW_RADIUS[s] for s in symbols], np.float32)[element]
    atoms = Atoms(position, radius, element, np.zeros(len(position), np.uint32),
                  np.arange(len(position), dtype=np.int32), symbols, ("A",))
    build_lod_from_atoms(atoms, path, {"name": path.name}, max_atoms_per_page=max_atoms_per_page)
    return path


def perspective(fov_y, aspect, near, far):
    f = 1 / np.tan(fov_y / 2)
    return np.array([[f / aspect, 0, 0, 0], [0, f, 0, 0],
                     [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)],
                     [0, 0, -1, 0]])


def orthographic(half_height, aspect, near, far):
    return np.array([[1 / (half_height * aspect), 0, 0, 0], [0, 1 / half_height, 0, 0],
                     [0, 0, -2 / (far - near), -(far + near) / (far - near)], [0, 0, 0, 1]])


def look_at(eye, target, up=(0.0, 0.0, 1.0)):
    """World-to-view matrix (float64) of a camera at `eye` looking at `target`, `up` upwards."""
    eye, target = np.asarray(eye, np.float64), np.asarray(target, np.float64)
    forward = (target - eye) / np.linalg.norm(target - eye)
    side = np.cross(forward, up)
    side /= np.linalg.norm(side)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = side, np.cross(side, forward), -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def camera_at(z, x=0.0, y=0.0):
    """View matrix of a camera at (x, y, z) looking down -z."""
    view = np.eye(4)
    view[:3, 3] = [-x, -y, -z]
    return view


class Scene:
    """
    A fresh Blender scene with the molod extension registered.

    Parameters
    ----------
    plain : bool
        Ambient occlusion and edges off and data sets coloured by element, as the tests of
        exact pixels and colours need (a fresh scene has both effects on and colours by chain
        in the shade of each copy). False: the defaults a user gets.
    """

    def __init__(self, plain=True):
        import bpy

        from molod_addon import register

        bpy.ops.wm.read_factory_settings(use_empty=True)
        register()
        self.scene.render.engine = "MOLOD"
        self.scene.render.film_transparent = True
        self.scene.view_layers[0].use_pass_z = True
        # Blender renders only scenes with a camera; the exact matrices come from the override
        camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
        self.scene.collection.objects.link(camera)
        self.scene.camera = camera
        self.plain = plain
        if plain:
            self.scene.molod.ambient_occlusion = self.scene.molod.edges = False

    @property
    def scene(self):
        """The current scene (a new one once a .blend is opened)."""
        import bpy

        return bpy.context.scene

    def add(self, lod_path, scale=1.0, location=(0, 0, 0), **settings):
        import bpy

        holder = bpy.data.objects.new(lod_path.stem, None)
        holder.scale = (scale,) * 3
        holder.location = location
        self.scene.collection.objects.link(holder)
        holder.molod.lod_path = str(lod_path)
        if self.plain:
            settings = {"colour_scheme": "ELEMENT", **settings}
        for key, value in settings.items():
            setattr(holder.molod, key, value)
        return holder

    def render(self, view, projection, size):
        """Render with exact matrices; returns the engine's last frame (colour, depth, stats)."""
        import bpy

        from molod_addon.blender import engine
        from molod_addon.blender.scene import CAMERA_OVERRIDE

        self.scene[CAMERA_OVERRIDE] = json.dumps(
            {"view": np.asarray(view).tolist(), "projection": np.asarray(projection).tolist()})
        self.scene.render.resolution_x, self.scene.render.resolution_y = size
        self.scene.render.resolution_percentage = 100
        engine.last_frame.clear()
        bpy.ops.render.render()
        assert engine.last_frame, "the MOLOD engine rendered nothing"
        return dict(engine.last_frame)

"""
Uniform blocks, each described once by the names and GLSL types of its members: the GLSL
struct the shaders see and the float32 array Python fills are both made from that
description, with std140 offsets (matrices column-major).
"""

import numpy as np

__all__ = ["UniformBlock", "FRAME_DATA"]

# std140 base alignment and size, in floats, of the member types used
_LAYOUT = {"float": (1, 1), "vec2": (2, 2), "vec4": (4, 4), "mat4": (4, 16)}


class UniformBlock:
    """
    Parameters
    ----------
    struct : str
        The GLSL struct's name.
    members : sequence of (str, str, str)
        Name, GLSL type (float, vec2, vec4, mat4) and what it holds, in order.
    """

    def __init__(self, struct, members):
        self.struct = struct
        self.members = tuple(members)
        self._slices = {}
        offset = 0
        for name, kind, _ in self.members:
            alignment, size = _LAYOUT[kind]
            offset += -offset % alignment
            self._slices[name] = slice(offset, offset + size)
            offset += size
        self.size = offset + (-offset % 4)  # a block is a whole number of vec4s

    def glsl(self):
        """The struct's GLSL definition."""
        lines = [f"  {kind} {name}; /* {what} */" for name, kind, what in self.members]
        return f"struct {self.struct} {{\n" + "\n".join(lines) + "\n};\n"

    def pack(self, **values):
        """A float32 array of the block with `values` set (matrices as row-major (4, 4)
        arrays); members not given are 0."""
        data = np.zeros(self.size, np.float32)
        for name, value in values.items():
            self.set(data, name, value)
        return data

    def set(self, data, name, value):
        """Set member `name` in an array made by :meth:`pack`."""
        value = np.asarray(value, np.float64)
        if value.ndim == 2:
            value = value.T  # GLSL matrices are column-major
        data[self._slices[name]] = value.ravel()


#: Per data set and frame: view to clip space, the viewport and the DISTANCE mode's band (Å).
#: (Each drawn entry's placement is in the frame's tables: core/frame.py frame_draws.)
FRAME_DATA = UniformBlock("FrameData", (
    ("projection", "mat4", "view to clip"),
    ("inverse_projection", "mat4", "clip to view"),
    ("viewport", "vec4", "x, y, width, height in pixels"),
    ("distance_band", "vec2", "DISTANCE: threshold - tolerance and 2 tolerance, Å"),
    ("level_offset", "float", "DISTANCE: levels the bound page lies above the basic level"),
))

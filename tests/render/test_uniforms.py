"""Uniform blocks: the std140 layout Python fills is the one the GLSL struct declares."""

import numpy as np

from molod_addon.render.uniforms import FRAME_DATA, UniformBlock


def test_frame_data_is_packed_as_std140_declares_it():
    projection = np.arange(16, dtype=np.float64).reshape(4, 4)
    data = FRAME_DATA.pack(projection=projection, viewport=(0, 0, 640, 480),
                           distance_band=(400.0, 200.0), level_offset=2)
    assert data.dtype == np.float32 and data.shape == (40,)  # 10 vec4s
    assert data[:16].tolist() == projection.T.ravel().tolist()  # column-major
    assert data[32:36].tolist() == [0, 0, 640, 480]
    assert data[36:40].tolist() == [400.0, 200.0, 2.0, 0.0]
    assert "  vec2 distance_band;" in FRAME_DATA.glsl()
    assert FRAME_DATA.glsl().startswith("struct FrameData {\n  mat4 projection;")


def test_members_are_aligned_as_std140_asks():
    block = UniformBlock("Probe", (("a", "float", ""), ("b", "vec2", ""), ("c", "vec4", ""),
                                   ("d", "float", "")))
    data = block.pack(a=1, b=(2, 3), c=(4, 5, 6, 7), d=8)
    # a at 0, b aligned to 2 floats, c to 4, d right after; 3 vec4s in all
    assert data.tolist() == [1, 0, 2, 3, 4, 5, 6, 7, 8, 0, 0, 0]

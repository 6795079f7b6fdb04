"""The programs of one pass that draws points agree on their bindings: a texture, uniform
buffer or image one of them binds is where the next reads it (``passes.points.Bindings``
binds each only where it changes)."""

import pytest

from molod_addon.render import shaders

#: The programs each point pass draws with, in one pass.
PASSES = {"impostor": (shaders.IMPOSTOR, shaders.PAGE_TEST, shaders.DEPTH_REDUCE),
          "surface lists": (shaders.SURFACE_LISTS, shaders.DEPTH_REDUCE)}


def _bindings(spec):
    """(kind, slot, name) of each binding of `spec`."""
    return ([("sampler", slot, name) for slot, _, name in spec.samplers]
            + [("block", slot, name) for slot, _, name in spec.uniform_buffers]
            + [("image", image[0], image[3]) for image in spec.images])


@pytest.mark.parametrize("programs", PASSES.values(), ids=PASSES.keys())
def test_each_name_has_one_slot_and_each_slot_one_name_within_a_pass(programs):
    slot_of, name_of = {}, {}
    for spec in programs:
        for kind, slot, name in _bindings(spec):
            assert slot_of.setdefault((kind, name), slot) == slot, (spec.name, name)
            assert name_of.setdefault((kind, slot), name) == name, (spec.name, slot)


def test_the_depth_reduction_reads_a_slot_no_point_program_samples():
    (reduced,) = shaders.DEPTH_REDUCE.samplers
    for spec in (shaders.IMPOSTOR, shaders.SURFACE_LISTS, shaders.PAGE_TEST):
        assert reduced[0] not in {slot for slot, _, _ in spec.samplers}

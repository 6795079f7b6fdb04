"""Units shared by the layers. Lengths in molod are Å; Blender's are its scene units."""

__all__ = ["BLENDER_UNITS_PER_ANGSTROM"]

#: Object scale of a data set: 1 Blender unit = 100 Å, so a 50 Å protein stands half a metre
#: tall beside the default cube and a 2,000 Å capsid twenty metres.
BLENDER_UNITS_PER_ANGSTROM = 0.01

"""Crafted `.lod` files: a copy of a file whose metadata, page table or page data a test
changes, with every checksum then recomputed as an honest writer would, so that what a
reader checks beyond its checksums is what the test exercises."""

import json
import struct
import zlib

import numpy as np

from preprocess.lodfile import (ATOM_FIELDS, INSTANCE_DTYPE, OPTIONAL_ATOM_FIELDS, LodFile,
                                atom_fields_crc, instance_table_crc, optional_fields,
                                page_level_crc)

# the header as preprocess/lodfile.py documents it
HEADER = struct.Struct("<8sIIQQQI")


class Crafted:
    """A copy of a .lod whose metadata, page table or page data are changed and whose
    checksums are then recomputed, as a writer would."""

    def __init__(self, source, target):
        self.path = target
        self.data = bytearray(source.read_bytes())
        self.magic, self.version, self.header_size, _, offset, size, _ = HEADER.unpack_from(
            self.data)
        self.meta_offset = offset
        self.metadata = json.loads(self.data[offset:offset + size])
        with LodFile(source) as lod:
            self.dtype = lod.pages.dtype
        self.pages = self.rows("pages", self.dtype).copy()
        self.pages_offset = self.metadata["sections"]["pages"]["offset"]

    def rows(self, name, dtype):
        spec = self.metadata["sections"][name]
        count = int(np.prod(spec["shape"]))
        start = spec["offset"]
        return np.frombuffer(self.data, dtype, count, start).reshape(spec["shape"][:1] + (
            [] if dtype.names else spec["shape"][1:]))

    def change_rows(self, name, dtype, change):
        """Change section `name` in place (a function of a writable copy of its rows)."""
        rows = self.rows(name, dtype).copy()
        change(rows)
        start = self.metadata["sections"][name]["offset"]
        self.data[start:start + rows.nbytes] = rows.tobytes()

    def recompute_page(self, page, level):
        """The CRC of one page's level, as an honest writer would compute it."""
        record = self.pages[page]
        start, count = int(record["offset"][level]), int(record["count"][level])
        points = self.rows(f"points_{level}", np.dtype("<u4"))[start:start + count]
        atom = self.rows(f"atom_{level}", np.dtype("<u2"))[start:start + count]
        self.pages["crc"][page, level] = page_level_crc(points, atom)

    def recompute_atoms(self, page):
        record = self.pages[page]
        start, count = int(record["offset"][0]), int(record["count"][0])
        dtypes = {**ATOM_FIELDS, **{name: OPTIONAL_ATOM_FIELDS[name]
                                    for name in optional_fields(self.metadata)}}
        fields = {name: self.rows(name, dtype)[start:start + count]
                  for name, dtype in dtypes.items()}
        self.pages["atom_crc"][page] = atom_fields_crc(fields)

    def recompute_instances(self):
        """The instance table's CRC (an instanced file's), as an honest writer would."""
        self.metadata["instances"]["crc"] = instance_table_crc(
            self.rows("instances", np.dtype(INSTANCE_DTYPE)),
            self.rows("instance_chains", np.dtype("<u4")))

    def as_before_0_5(self):
        """The file as molod preprocess < 0.5 wrote it: no ``visibility``, ``visibility_crc``
        or ``displacement`` section or table (the bytes stay, unreferenced)."""
        for name in ("visibility", "visibility_crc", "displacement"):
            del self.metadata["sections"][name]
        for name in ("visibility", "displacement"):
            del self.metadata[name]
        for page in range(len(self.pages)):
            self.recompute_atoms(page)
        return self

    def write(self, blob=None):
        start = self.pages_offset
        self.data[start:start + self.pages.nbytes] = self.pages.tobytes()
        if blob is None:
            self.metadata["pages_crc"] = zlib.crc32(self.pages.tobytes())
            blob = json.dumps(self.metadata).encode()
        data = self.data[:self.meta_offset] + blob
        HEADER.pack_into(data, 0, self.magic, self.version, self.header_size, len(data),
                         self.meta_offset, len(blob), zlib.crc32(blob))
        self.path.write_bytes(data)
        return self.path

"""The import dialog's assembly list, read in a child process: what it says and when."""

import pytest
import sys

from molod_addon.core.assembly_listing import AssemblyListing, assembly_line

from conftest import ROOT, data_file


@pytest.mark.slow
def test_the_listing_arrives_later_and_describes_each_assembly():
    listing = AssemblyListing(data_file("1sva.cif.gz"), ROOT, python=sys.executable)
    assert listing.poll() == "running"  # parsing 1sva.cif.gz takes about 2 s
    assert listing.wait(120) == "done"
    lines = [assembly_line(entry) for entry in listing.assemblies]
    # all six read "author_defined_assembly" in the file: the sizes tell them apart
    assert lines == [
        "1: author defined assembly, 60 copies, 360 chains, 958,980 atoms",
        "2: author defined assembly, 1 copy, 6 chains, 15,983 atoms",
        "3: author defined assembly, 5 copies, 30 chains, 79,915 atoms",
        "4: author defined assembly, 6 copies, 36 chains, 95,898 atoms",
        "5: author defined assembly, 1 copy, 6 chains, 15,983 atoms",
        "6: author defined assembly, 5 copies, 30 chains, 79,915 atoms",
    ]


def test_an_assembly_too_large_to_build_is_listed_without_its_chains():
    entry = {"id": "1", "name": "", "operators": 216_000, "chains": None,
             "atoms": 1_021_680_000}
    assert assembly_line(entry) == "1, 216,000 copies, ? chains, 1,021,680,000 atoms"


@pytest.mark.slow
def test_a_file_that_cannot_be_read_is_one_line(tmp_path):
    broken = tmp_path / "broken.cif"
    broken.write_text("data_x\nloop_\n_atom_site.id\n")
    listing = AssemblyListing(broken, ROOT, python=sys.executable)
    assert listing.wait(120) == "failed"
    assert listing.error.startswith(f"{broken}: ") and "\n" not in listing.error
    assert listing.assemblies is None

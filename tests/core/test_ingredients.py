"""The ingredients of an ensemble (PetWorld's SARS-CoV-2 virion, read per model): their
copies and atoms as the data set lists them, the colour scheme by ingredient, and the pages a
hidden ingredient takes out of a frame."""

import numpy as np
import pytest

from molod_addon.core.colouring import ChainStyle
from molod_addon.core.dataset import Dataset

from conftest import INGREDIENTS, VIRION_ATOMS


@pytest.fixture(scope="module")
def virion(lod_virion):
    return Dataset(lod_virion)


pytestmark = pytest.mark.slow  # the virion's build (some 10 s)


def test_each_ingredient_is_listed_with_its_copies_and_atoms(virion):
    names, copies, atoms = virion.ingredients
    assert list(zip(names, copies.tolist(), atoms.tolist())) == [
        (name, count, each * count) for name, _, each, count in INGREDIENTS]
    assert atoms.sum() == virion.points_total == VIRION_ATOMS
    # the chain groups are the ingredients: hiding one hides all of its chains
    assert virion.chain_groups[0] == names
    assert "INGREDIENT" in virion.colour_schemes


def test_by_ingredient_every_atom_of_a_copy_takes_its_ingredients_colour(virion):
    names = virion.ingredients[0]
    prototype = virion._lod.instances["prototype"][virion.page_instance]
    ingredient = [virion.metadata["prototypes"][p]["ingredient"] for p in prototype]
    colour_of = {}
    for page in range(virion.n_pages):
        words = np.unique(virion.colours(page, 0, "INGREDIENT"))
        assert len(words) == 1, (page, ingredient[page])
        assert colour_of.setdefault(ingredient[page], int(words[0])) == int(words[0])
    assert sorted(colour_of) == sorted(names)
    assert len(set(colour_of.values())) == len(names)  # eight ingredients, eight colours


def test_a_hidden_ingredient_takes_exactly_its_copies_pages_out(virion):
    prototype = virion._lod.instances["prototype"][virion.page_instance]
    ingredient = np.array([virion.metadata["prototypes"][p]["ingredient"]
                           for p in prototype])
    assert virion.hidden_pages(ChainStyle()) is None
    for hidden in ({"S"}, {"membrane_rho", "membrane_tri"}):
        pages = virion.hidden_pages(ChainStyle(hidden=frozenset(hidden)))
        assert np.array_equal(pages, np.isin(ingredient, sorted(hidden)))
        assert virion.counts[pages, 0].sum() == sum(
            each * count for name, _, each, count in INGREDIENTS if name in hidden)


def test_a_file_without_ingredients_says_why_it_cannot_be_coloured_by_them(lod_1f2n):
    dataset = Dataset(lod_1f2n)
    assert dataset.ingredients is None and "INGREDIENT" not in dataset.colour_schemes
    assert dataset.missing_for("INGREDIENT") == (
        "This .lod has no ingredients: it is not an ensemble (a PetWorld model), or was "
        "built flattened")
    with pytest.raises(ValueError, match="has no ingredients"):
        dataset.colours(0, 0, "INGREDIENT")

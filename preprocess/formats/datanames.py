"""
The data names of a PDBx file, checked for what would make it mean two things: a column given
twice in one category, or a category given in two places of one block (two ``atom_site``
loops). Parsers resolve either silently and each its own way (biotite interleaves a column
given twice and keeps the last of two loops; a reader of the first loop keeps the first), so
such a file is refused, the same way by every reader: the in-memory one and the chunked one
feed the same lines through :class:`DataNames`, a BinaryCIF file's names are checked by
:func:`check_binary_names`.

Names are compared as CIF compares them, without regard to case; a message gives the name as
written.
"""

__all__ = ["AmbiguousNames", "DataNames", "check_binary_names"]


class AmbiguousNames(ValueError):
    """A column given twice, or a category given in two places of one block; the message
    names it (``column atom_site.cartn_x given twice``)."""


class DataNames:
    """
    The data names of an mmCIF text, fed a line at a time (:meth:`feed`); raises
    :class:`AmbiguousNames` at the first that repeats what its block already said.

    A reader that skips lines of values without feeding them (the rows of a loop) says so
    with :meth:`values`, so that a name after them starts a new place of its category.
    """

    def __init__(self):
        self._categories = set()  # of the current block
        self._category = None  # of the current place
        self._items = set()  # its names
        self._place = None  # "loop header", "loop rows", "pairs" (name-value pairs) or None
        self._text_field = False  # between two lines that start with ';'

    def feed(self, line):
        """Take one line of the text (str, with or without its line end)."""
        if self._text_field or line.startswith(";"):
            # a multi-line value: nothing in it is a name
            self._text_field = not self._text_field if line.startswith(";") else True
            self.values()
            return
        token = line.strip()
        if not token or token.startswith("#"):
            return
        word = token.split(None, 1)[0].lower()
        if word.startswith("data_"):
            self.__init__()
        elif word == "loop_":
            self._place, self._category = "loop header", None
        elif word.startswith("_"):
            self._name(token.split(None, 1)[0][1:])
        else:
            self.values()

    def values(self):
        """Values came (fed, or skipped by the reader): a loop's header has ended."""
        if self._place == "loop header":
            self._place = "loop rows"

    def _name(self, name):
        category, _, item = name.lower().partition(".")
        if self._place == "loop header":
            same_place = category == self._category
        else:  # a name after a loop's rows, or among name-value pairs
            same_place = self._place == "pairs" and category == self._category
            self._place = "pairs"
        if not same_place:
            if category in self._categories:
                raise AmbiguousNames(f"category {name.partition('.')[0]} given twice")
            self._categories.add(category)
            self._category, self._items = category, set()
        if item in self._items:
            raise AmbiguousNames(f"column {name} given twice")
        self._items.add(item)


def check_binary_names(content):
    """
    Refuse a BinaryCIF file (its decoded MessagePack `content`) with a category given twice
    in one block or a column given twice in one category.

    Raises
    ------
    AmbiguousNames
    """
    for block in content.get("dataBlocks", ()):
        categories = set()
        for category in block.get("categories", ()):
            name = str(category.get("name", "")).lstrip("_")
            if name.lower() in categories:
                raise AmbiguousNames(f"category {name} given twice")
            categories.add(name.lower())
            columns = set()
            for column in category.get("columns", ()):
                item = str(column.get("name", ""))
                if item.lower() in columns:
                    raise AmbiguousNames(f"column {name}.{item} given twice")
                columns.add(item.lower())

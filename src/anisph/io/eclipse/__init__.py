"""Eclipse decks: the tokenizer, the deck's meaning, and the grid built from it.

:mod:`~anisph.io.eclipse.parser`
    the keywords of a deck and its includes: comments, repeats, defaults, quotes, records
:mod:`~anisph.io.eclipse.deck`
    :func:`read_deck`: the arrays, geometry keywords, faults and initial wells as a :class:`Deck`
:mod:`~anisph.io.eclipse.build`
    :func:`build`: a Deck as a CartesianGrid or a CornerPointGrid
:mod:`~anisph.io.eclipse.opm`
    the same grid read by OPM (optional: ``anisph[eclipse]``), to check this reader against

:func:`anisph.read_grid` reads a deck with :func:`read_deck` and :func:`build`.
"""

from .build import build, face_multipliers
from .deck import Deck, DeckWell, read_deck

__all__ = ["Deck", "DeckWell", "build", "face_multipliers", "read_deck"]

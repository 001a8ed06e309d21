"""Eclipse deck files as a stream of keywords: the tokenizer and the record reader.

A deck is a sequence of keywords (an upper-case name at the start of a line), each followed by
data in one of the forms the caller names in ``formats``:

- ``"none"``: no data (section names, ``OIL``, ``ENDBOX`` ...);
- ``"text"``: the next non-blank line, as is (``TITLE``);
- ``"array"``: numbers up to a ``/`` (``PERMX``, ``ZCORN`` ...), with ``N*value`` repeats;
- ``"record"``: one record of items up to a ``/`` (``DIMENS``, ``BOX`` ...);
- ``"records"``: records, each ended by ``/``, the keyword by an empty record, a lone ``/``
  (``EQUALS``, ``COMPDAT`` ...).

Items of records are whitespace-separated, quoted (``'...'`` or ``"..."``, spaces allowed) or
bare; ``N*value`` repeats an item N times and ``N*`` (``1*`` ...) defaults N items. ``--`` starts a
comment outside quotes; text after a record's ``/`` on its line is commentary. ``INCLUDE`` reads
the named file in place, relative to the including file's folder (else to the top deck's folder,
as Eclipse resolves them), and refuses cycles; ``ENDINC`` ends an included file, ``END`` the deck.

A keyword the caller gives no format for is skipped: its data runs to the next line that starts
with a keyword (``RPT*`` keywords: to their ``/``), which passes the multi-record tables of the
PROPS, SOLUTION and SUMMARY sections (``PVTO``, ``SWOF``, ``BPR`` ...).

Errors are :class:`ValueError` whose message names the file, the keyword and its line.
"""

from __future__ import annotations

import gzip
import os
import re
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = ["FORMATS", "Keyword", "Record", "read_keywords", "read_text"]

FORMATS = ("none", "text", "array", "record", "records")
"""The forms of a keyword's data (see the module's docstring)."""

KEYWORD = re.compile(r"[A-Z][A-Z0-9_+-]*\Z")
"""A keyword's name: upper-case letters, digits and ``_ + -``, starting with a letter."""

_NOT_KEYWORDS = frozenset({"NAN", "INF", "INFINITY"})
_KEY_LINE = re.compile(r"^[ \t]*([A-Z][A-Z0-9_+-]*)(?=[ \t/]|$)", re.MULTILINE)
_COMMENT = re.compile(r"--[^\n]*")
_COMMENT_OR_QUOTE = re.compile(r"'[^'\n]*'|\"[^\"\n]*\"|--[^\n]*")
_NAME = re.compile(r"\s*([^\s/]+)")
_TEXT = re.compile(r"\s*(\S[^\n]*)")
_SPACE = re.compile(r"\s*")
_TOKEN = re.compile(r"""'([^'\n]*)'|"([^"\n]*)"|(/)|([^\s/'"]+)(?:'([^'\n]*)'|"([^"\n]*)")?""")
_REPEAT = re.compile(r"(\d+)\*(.*)\Z", re.DOTALL)


@dataclass(frozen=True, eq=False)
class Record:
    """One ``/``-ended record of a keyword.

    Attributes
    ----------
    line : int, the line of its first item
    items : tuple of str or None; quoted items without their quotes, ``N*value`` expanded, None for
        each item ``N*`` defaults
    """

    line: int
    items: tuple[str | None, ...]


@dataclass(frozen=True, eq=False)
class Keyword:
    """A keyword of a deck with its data.

    Attributes
    ----------
    name : str
    file : Path, the file it is in (as the deck or its INCLUDE names it)
    line : int, 1-based
    values : (m,) float array of an ``"array"`` keyword, else None
    records : the records of a ``"record"`` (one) or ``"records"`` keyword
    text : the line of a ``"text"`` keyword, else None
    skipped : True for a keyword without a format: its data was passed over
    has_data : whether a skipped keyword had data
    """

    name: str
    file: Path
    line: int
    values: NDArray[np.float64] | None = None
    records: tuple[Record, ...] = ()
    text: str | None = None
    skipped: bool = False
    has_data: bool = False

    @property
    def where(self) -> str:
        """``"file: NAME (line N)"``, the prefix of the deck's messages about this keyword."""
        return f"{self.file}: {self.name} (line {self.line})"


def read_text(path: str | os.PathLike[str]) -> str:
    """The text of ``path``, plain or gzip-compressed (a ``.gz`` suffix or the gzip magic bytes).

    Raises
    ------
    ValueError
        No such file, or it cannot be read.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    with open(path, "rb") as f:
        magic = f.read(2)
    try:
        if path.suffix == ".gz" or magic == b"\x1f\x8b":
            with gzip.open(path, "rt", encoding="utf-8", errors="replace") as f:
                return f.read()
        return path.read_text(encoding="utf-8", errors="replace")
    except (OSError, EOFError) as exc:
        raise ValueError(f"{path}: cannot be read: {exc}") from None


def read_keywords(
    path: str | os.PathLike[str], formats: Mapping[str, str], text: str | None = None
) -> Iterator[Keyword]:
    """The keywords of the deck ``path`` and of the files it includes, in order.

    Parameters
    ----------
    path : str or path-like
        The deck, plain or gzip-compressed.
    formats : mapping keyword name -> one of :data:`FORMATS`
        How to read each keyword's data; keywords not named are skipped (``Keyword.skipped``).
        ``INCLUDE``, ``ENDINC`` and ``END`` are the reader's own.
    text : str, optional
        The deck's text when the caller has read it already.

    Yields
    ------
    Keyword

    Raises
    ------
    ValueError
        Data outside a keyword, data not ended by ``/``, a bad number or repeat, an unmatched
        quote, a missing or cyclic include; the message names the file, keyword and line.
    """
    bad = {name: form for name, form in formats.items() if form not in FORMATS}
    if bad:
        raise ValueError(f"formats: unknown forms {bad} (known: {', '.join(FORMATS)})")
    path = Path(path)
    reader = _Reader(formats, path)
    yield from reader.file(path, read_text(path) if text is None else text, [path.resolve()])


class _Source:
    """One file's comment-free text and the line of a position in it."""

    def __init__(self, file: Path, text: str) -> None:
        self.file = file
        if "--" in text:
            if "'" in text or '"' in text:
                text = _COMMENT_OR_QUOTE.sub(lambda m: "" if m[0][0] == "-" else m[0], text)
            else:
                text = _COMMENT.sub("", text)
        self.text = text
        self._pos = 0
        self._line = 1

    def line(self, pos: int) -> int:
        """The 1-based line of position ``pos``; counts forward from the last call's position."""
        if pos < self._pos:
            self._pos, self._line = 0, 1
        self._line += self.text.count("\n", self._pos, pos)
        self._pos = pos
        return self._line

    def end_of_line(self, pos: int) -> int:
        """The position after the newline that ends the line of ``pos``."""
        nl = self.text.find("\n", pos)
        return len(self.text) if nl < 0 else nl + 1


class _Reader:
    def __init__(self, formats: Mapping[str, str], root: Path) -> None:
        self.formats = formats
        self.root = root
        self.ended = False

    def file(self, file: Path, text: str, stack: list[Path]) -> Iterator[Keyword]:
        src = _Source(file, text)
        text = src.text
        pos = 0
        while not self.ended:
            m = _NAME.match(text, pos)
            if m is None:
                rest = text[pos:].lstrip()
                if rest:
                    self._not_keyword(src, len(text) - len(rest), rest[0])
                return
            name, start, after = m[1], m.start(1), m.end(1)
            if not _is_keyword(name):
                self._not_keyword(src, start, name)
            line = src.line(start)
            kw = Keyword(name, file, line)
            if name == "END":
                self.ended = True
                return
            if name == "ENDINC":
                return
            if name == "INCLUDE":
                records, pos = self._records(src, kw, after, many=False)
                target, shown = self._include(file, records, stack, kw)
                yield from self.file(shown, read_text(target), [*stack, target])
                continue
            form = self.formats.get(name)
            if form == "none":
                pos = src.end_of_line(after)  # Eclipse reads nothing after a keyword's name
                yield kw
            elif form == "text":
                m = _TEXT.match(text, src.end_of_line(after))
                if m is None:
                    raise ValueError(f"{kw.where}: no text before the end of the file")
                pos = m.end()
                yield Keyword(name, file, line, text=m[1].strip())
            elif form == "array":
                values, pos = self._array(src, kw, after)
                yield Keyword(name, file, line, values=values)
            elif form in ("record", "records"):
                records, pos = self._records(src, kw, after, many=form == "records")
                yield Keyword(name, file, line, records=tuple(records))
            else:
                pos, has_data = self._skip(src, name, after)
                yield Keyword(name, file, line, skipped=True, has_data=has_data)

    # -- the forms --

    def _array(self, src: _Source, kw: Keyword, start: int) -> tuple[NDArray[np.float64], int]:
        text = src.text
        slash = text.find("/", start)
        stop = len(text) if slash < 0 else slash
        for m in _KEY_LINE.finditer(text, start, stop):
            if m[1] not in _NOT_KEYWORDS:
                raise ValueError(
                    f"{kw.where}: data not terminated by '/' before keyword {m[1]} "
                    f"(line {src.line(m.start(1))})"
                )
        if slash < 0:
            raise ValueError(f"{kw.where}: data not terminated by '/' before the end of the file")
        return _numbers(src, kw, start, slash), src.end_of_line(slash)

    def _records(self, src: _Source, kw: Keyword, pos: int, many: bool) -> tuple[list[Record], int]:
        """The records from ``pos``: one (``many`` False) or up to a lone ``/``; and the position
        after them."""
        text = src.text
        records: list[Record] = []
        items: list[str | None] = []
        line = 0
        while True:
            pos = _SPACE.match(text, pos).end()  # type: ignore[union-attr]
            if pos >= len(text):
                what = "records not closed by a lone '/'" if many else "data not terminated by '/'"
                raise ValueError(f"{kw.where}: {what} before the end of the file")
            m = _TOKEN.match(text, pos)
            if m is None:
                raise ValueError(
                    f"{kw.where}: unmatched quote on line {src.line(pos)}: {_line_at(text, pos)!r}"
                )
            if not items:
                line = src.line(pos)
            if m[3]:  # a record's '/': the rest of its line is commentary
                pos = src.end_of_line(m.end())
                if many and not items:
                    return records, pos
                records.append(Record(line, tuple(items)))
                if not many:
                    return records, pos
                items = []
                continue
            if m[4] is not None and m[5] is None and m[6] is None:
                self._check_not_keyword(src, kw, m[4], m.start(), not items, many)
            items.extend(_items(m, kw, src))
            pos = m.end()

    def _check_not_keyword(
        self, src: _Source, kw: Keyword, token: str, pos: int, first: bool, many: bool
    ) -> None:
        """A bare token at a line's start that names a keyword of another form than an array (or,
        inside a record, any keyword) means the ``/`` before it is missing."""
        form = self.formats.get(token)
        if form is None and token not in ("INCLUDE", "END", "ENDINC"):
            return
        if first and form == "array":
            return  # an array's name is the first item of EQUALS, COPY ... records
        start = src.text.rfind("\n", 0, pos) + 1
        if src.text[start:pos].strip():
            return
        what = (
            "records not closed by a lone '/'" if many and first else "data not terminated by '/'"
        )
        raise ValueError(f"{kw.where}: {what} before keyword {token} (line {src.line(pos)})")

    def _skip(self, src: _Source, name: str, start: int) -> tuple[int, bool]:
        """Pass over an unknown keyword's data: to its ``/`` (``RPT*``) or to the next line that
        starts with a keyword. Returns the position after it and whether there was data.

        A word that starts a line is a keyword when it is alone on its line, or names a keyword
        with data (an array, record, INCLUDE): a bare name in the data, such as the group of
        ``GCONPROD``'s ``FIELD ORAT 1000 /``, is not (FIELD takes no data)."""
        text = src.text
        if name.startswith("RPT"):
            slash = text.find("/", start)
            if slash >= 0:
                return src.end_of_line(slash), True
        nl = text.find("\n", start)
        if nl < 0:
            return len(text), bool(text[start:].strip())
        for m in _KEY_LINE.finditer(text, nl):
            token = m[1]
            if token in _NOT_KEYWORDS:
                continue
            form = self.formats.get(token)
            if (form is None or form == "none") and token not in ("INCLUDE", "END", "ENDINC"):
                rest = text[m.end(1) : src.end_of_line(m.end(1))].strip()
                if rest not in ("", "/"):
                    continue
            return m.start(1), bool(text[start : m.start(1)].strip())
        return len(text), bool(text[start:].strip())

    def _include(
        self, file: Path, records: list[Record], stack: list[Path], kw: Keyword
    ) -> tuple[Path, Path]:
        """The resolved path of an INCLUDE and the path its messages name."""
        items = [i for i in records[0].items if i is not None] if records else []
        if len(items) != 1:
            raise ValueError(f"{kw.where}: expected one file name, got {items}")
        name = items[0]
        if "$" in name:
            raise ValueError(f"{kw.where}: {name}: path aliases ($NAME, PATHS) are not supported")
        shown = file.parent / name
        target = shown.resolve()
        if not target.is_file() and (self.root.parent / name).is_file():
            shown = self.root.parent / name
            target = shown.resolve()
        if target in stack:
            raise ValueError(f"{kw.where}: include cycle: {name} ({target}) is already being read")
        if not target.is_file():
            raise ValueError(f"{kw.where}: included file {name} ({target}) not found")
        return target, shown

    def _not_keyword(self, src: _Source, pos: int, token: str) -> None:
        raise ValueError(
            f"{src.file}: line {src.line(pos)}: expected a keyword, got {token!r} (data outside a "
            "keyword, or a keyword's data ended early by '/')"
        )


# -- tokens ---------------------------------------------------------------------------------------


def _is_keyword(token: str) -> bool:
    return bool(KEYWORD.match(token)) and token not in _NOT_KEYWORDS


def _line_at(text: str, pos: int) -> str:
    start = text.rfind("\n", 0, pos) + 1
    stop = text.find("\n", pos)
    return text[start : len(text) if stop < 0 else stop].strip()


def _items(m: re.Match[str], kw: Keyword, src: _Source) -> list[str | None]:
    """The items of one token: a string, or N copies of a value, or N defaults."""
    if m[1] is not None or m[2] is not None:
        return [m[1] if m[1] is not None else m[2]]
    bare = m[4]
    glued = m[5] if m[5] is not None else m[6]
    rep = _REPEAT.match(bare)
    if rep is None:
        if glued is not None:
            raise ValueError(
                f"{kw.where}: bad item {m[0]!r} on line {src.line(m.start())} (a quote inside a "
                "word)"
            )
        return [bare]
    count = int(rep[1])
    value = glued if glued is not None else rep[2]
    if count < 1:
        raise ValueError(
            f"{kw.where}: bad repeat {m[0]!r} on line {src.line(m.start())} (N*value or N* with N "
            "a positive integer)"
        )
    return [value if value or glued is not None else None] * count


def _parse_floats(text: str) -> NDArray[np.float64] | None:
    """Whitespace-separated numbers, or None when a token is not a number."""
    if not text.strip():
        return np.zeros(0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            return np.fromstring(text, sep=" ")
    except (ValueError, DeprecationWarning):
        return None


def _numbers(src: _Source, kw: Keyword, start: int, stop: int) -> NDArray[np.float64]:
    """The numbers of ``src.text[start:stop]`` with ``N*value`` repeats expanded."""
    text = src.text[start:stop]
    if "*" not in text:
        values = _parse_floats(text)
        if values is None:
            line, token = _bad_token(src, start, stop)
            raise ValueError(f"{kw.where}: bad number {token!r} on line {line}")
        return values
    tokens = text.split()
    counts = np.ones(len(tokens), dtype=np.int64)
    for idx in [i for i, t in enumerate(tokens) if "*" in t]:
        m = _REPEAT.match(tokens[idx])
        if not m or int(m.group(1)) < 1 or not m.group(2):
            line = src.line(start) + _line_of_token(text, idx)
            raise ValueError(
                f"{kw.where}: bad repeat {tokens[idx]!r} on line {line} (N*value with N a positive "
                "integer and a value; defaults N* are not supported in arrays)"
            )
        counts[idx] = int(m.group(1))
        tokens[idx] = m.group(2)
    try:
        values = np.array(tokens, dtype=np.float64)
    except ValueError:
        line, token = _bad_token(src, start, stop)
        raise ValueError(f"{kw.where}: bad number {token!r} on line {line}") from None
    return np.repeat(values, counts)


def _bad_token(src: _Source, start: int, stop: int) -> tuple[int, str]:
    """The line and text of the first token in ``src.text[start:stop]`` that is not a number."""
    first = src.line(start)
    for offset, line in enumerate(src.text[start:stop].split("\n")):
        for token in line.split():
            m = _REPEAT.match(token)
            try:
                float(m.group(2) if m else token)
            except ValueError:
                return first + offset, token
    return first, ""


def _line_of_token(text: str, index: int) -> int:
    """The line offset, within ``text``, of its ``index``-th whitespace-separated token."""
    seen = 0
    for offset, line in enumerate(text.split("\n")):
        seen += len(line.split())
        if seen > index:
            return offset
    return 0

"""Bounds on a case file's TOML, checked before it is parsed and after.

The standard parser (``tomllib``) is quadratic in the parts of a dotted key (a 40 KB line
``a.b.b.b... = 1`` of 20,000 parts took 44 to 58 s, and 40,000 parts ran out of memory) and
recursive in the nesting of arrays and inline tables; the 10 MiB cap on a case file
(``io.inputs.MAX_CASE_BYTES``) bounds neither. :func:`check_toml_text` reads the text once, in
time linear in its length, and refuses before parsing:

- a key (a dotted key, or a table header ``[a.b.c]``) of more than :data:`MAX_TOML_DEPTH` parts;
- arrays and inline tables nested more than :data:`MAX_TOML_DEPTH` levels deep;
- more than :data:`MAX_TOML_ENTRIES` entries (keys, table headers and array elements in all;
  the largest case, a 100,000-point wind table of vectors beside a 100,000-point C_D table,
  has about 600,000), or more than :data:`MAX_TOML_ITEMS` keys, tables, arrays, strings and
  comments (that case has about 200,000), each of which takes the parser a step of its own.

:func:`check_document` then checks the parsed tables: nesting (of tables, arrays and dotted keys
together) at most :data:`MAX_TOML_DEPTH` levels, and no integer beyond the range of a float
(``diameter = 1111...`` of 400 digits), each refused in one line naming the file and the key.
Integers are otherwise what TOML says they are: ``0x10``, ``0o20``, ``0b10000`` and ``1_6``
are all 16, read and range-checked like ``16`` (``docs/case-format.md``).
"""

from __future__ import annotations

import re
from typing import Any

from ..errors import InputError

#: Deepest nesting of tables and arrays accepted in a case file (a case needs 3), and the most
#: parts of a dotted key or a table header.
MAX_TOML_DEPTH = 32
#: Most entries (keys, table headers, array elements) a case file may hold.
MAX_TOML_ENTRIES = 1_000_000
#: Most keys, table headers, arrays, inline tables, strings and comments a case file may hold
#: (the largest case, tables of 100,000 vectors and 100,000 C_D points, has about 200,000).
MAX_TOML_ITEMS = 250_000

# What the scan looks at, by context: in a key (or a table header) the dots count; in a value
# at the top level only the start of an array or inline table and the end of the line matter;
# inside an inline table the brackets and the commas; inside an array the brackets (its commas
# are counted between them at once). Strings and comments are skipped whole.
_KEY = re.compile(r"\"\"\"|'''|[\"'#\[\]{},=.\n]")
_TOP_VALUE = re.compile(r"\"\"\"|'''|[\"'#\[{\n]")
_INLINE = re.compile(r"\"\"\"|'''|[\"'#\[\]{},]")
_ARRAY = re.compile(r"\"\"\"|'''|[\"'#\[\]{}]")
_BLANK = re.compile(r"[ \t\r\n]*")
_QUOTES = frozenset(('"', "'", '"""', "'''"))
_BASIC_END = re.compile(r'(?:[^"\\\n]|\\.)*"')
_ML_BASIC_END = re.compile(r'(?:[^"\\]|\\.|"(?!""))*"""', re.DOTALL)


class _Scan:
    """The state of :func:`check_toml_text`'s one pass over the text."""

    def __init__(self, text: str, source: str) -> None:
        self.text, self.source = text, source
        self.stack: list[str] = []  # "[" (array) or "{" (inline table), innermost last
        self.in_key = True  # before the '=' of a key/value pair (or in a table header)
        self.header = False
        self.parts = 1  # parts of the key being read
        self.entries = 0
        self.items = 0

    def fail(self, pos: int, problem: str) -> InputError:
        line = self.text.count("\n", 0, pos) + 1
        return InputError(self.source, "", f"{problem} at line {line}")

    def pattern(self) -> re.Pattern[str]:
        if self.in_key:
            return _KEY
        if not self.stack:
            return _TOP_VALUE
        return _ARRAY if self.stack[-1] == "[" else _INLINE

    def skip_string(self, token: str, pos: int) -> int | None:
        """The position after the string that starts with ``token`` at ``pos``; None when it is
        not closed (the parser reports that)."""
        text = self.text
        if token == '"':
            m = _BASIC_END.match(text, pos)
            return m.end() if m else None
        if token == "'":
            end = text.find("'", pos)
            return None if end < 0 or "\n" in text[pos:end] else end + 1
        if token == '"""':
            m = _ML_BASIC_END.match(text, pos)
            end = m.end() if m else -1
        else:
            end = text.find(token, pos)
            end = end + 3 if end >= 0 else -1
        if end < 0:
            return None
        extra = 0  # a multi-line string may end in one or two quotes before its delimiter
        while extra < 2 and end < len(text) and text[end] == token[0]:
            end, extra = end + 1, extra + 1
        return end

    def count_entries(self, count: int, pos: int) -> None:
        self.entries += count
        if self.entries > MAX_TOML_ENTRIES:
            raise self.fail(
                pos, f"too many entries (more than {MAX_TOML_ENTRIES:,} keys, tables and array elements)"
            )

    def count_item(self, pos: int) -> None:
        """One key, table header, array, inline table, string or comment: what the scan (and the
        parser) takes one step each for."""
        self.items += 1
        if self.items > MAX_TOML_ITEMS:
            raise self.fail(
                pos,
                f"too many items (more than {MAX_TOML_ITEMS:,} keys, tables, arrays, strings and comments)",
            )
        self.count_entries(1, pos)

    def structure(self, token: str, pos: int) -> int:
        """Follow one structural token (a new line, ``. = , [ { ] }``) that ends at ``pos``;
        the position to go on from."""
        if token == "\n":
            if not self.stack:  # a new line at the top level: a key or a header follows
                self.in_key, self.header, self.parts = True, False, 1
            return _BLANK.match(self.text, pos).end()  # type: ignore[union-attr]  # blank lines at once
        elif token == ".":
            self.parts += 1
            if self.parts > MAX_TOML_DEPTH:
                raise self.fail(
                    pos, f"nested too deeply (at most {MAX_TOML_DEPTH} levels): a key of more than "
                    f"{MAX_TOML_DEPTH} parts"
                )  # fmt: skip
        elif token in "=,":
            self.count_item(pos) if token == "=" else self.count_entries(1, pos)
            self.in_key = token == "," and self.stack[-1:] == ["{"]
            self.parts = 1
        elif token in "[{":
            self.count_item(pos)
            if token == "[" and self.in_key and not self.stack:  # a table header [a.b] or [[a.b]]
                self.header, self.parts = True, 1
                return pos + 1 if self.text.startswith("[", pos) else pos
            if len(self.stack) >= MAX_TOML_DEPTH:
                raise self.fail(pos, f"nested too deeply (at most {MAX_TOML_DEPTH} levels)")
            self.stack.append(token)
            self.in_key, self.parts = token == "{", 1
        elif self.header:  # the ']' that closes a header
            self.header, self.parts = False, 1
        elif self.stack:
            self.stack.pop()
            self.in_key = False
        return pos


def check_toml_text(text: str, source: str) -> None:
    """Refuse, before it is parsed, TOML text that would take the parser too long or too deep.

    Parameters
    ----------
    text : str
        The whole text of a case file.
    source : str
        Its name, for the message.

    Raises
    ------
    InputError
        ``FILE: nested too deeply (at most 32 levels) at line N`` (arrays, inline tables or the
        parts of a key) or ``too many entries (more than 1,000,000 ...) at line N``. Text the
        scan cannot follow (an unclosed string) is left to the parser, which reports it.

    Examples
    --------
    >>> check_toml_text('a.b.c = [1, 2, {x = "]"}]  # [[', "ok.toml")
    >>> try:
    ...     check_toml_text("a" + ".b" * 40 + " = 1", "deep.toml")
    ... except InputError as exc:
    ...     print(exc)
    deep.toml: nested too deeply (at most 32 levels): a key of more than 32 parts at line 1
    """
    scan = _Scan(text, source)
    pos, size = 0, len(text)
    while pos < size:
        pattern = scan.pattern()
        m = pattern.search(text, pos)
        if m is None:
            return
        if pattern is _ARRAY:  # the commas up to the token: the array's elements, counted at once
            scan.count_entries(text.count(",", pos, m.start()), m.start())
        token, pos = m.group(), m.end()
        if token in _QUOTES or token == "#":
            scan.count_item(pos)
        if token in _QUOTES:
            end = scan.skip_string(token, pos)
            if end is None:
                return
            pos = end
        elif token == "#":
            end = text.find("\n", pos)
            pos = size if end < 0 else end
        else:
            pos = scan.structure(token, pos)


def _integer_problem(value: int) -> str | None:
    """Why an integer cannot be read as a number, or None."""
    try:
        float(value)
    except OverflowError:
        digits = len(str(abs(value))) if abs(value).bit_length() < 20_000 else None
        size = f"{digits} digits" if digits is not None else f"{abs(value).bit_length()} bits"
        return f"an integer of {size} is beyond the range of a number (about 1.8e308 in magnitude)"
    return None


def check_document(data: dict[str, Any], source: str) -> None:
    """Refuse a parsed case whose nesting is deeper than :data:`MAX_TOML_DEPTH` levels, or that
    holds an integer no float can hold, naming the key (``[segment] diameter``, ``[wind]
    heights: entry 3``). Without recursion.

    Examples
    --------
    >>> try:
    ...     check_document({"segment": {"diameter": 10**400}}, "big.toml")
    ... except InputError as exc:
    ...     print(exc)
    big.toml: [segment] diameter: an integer of 401 digits is beyond the range of a number (about 1.8e308 in magnitude)
    """
    # value, its depth, the table it is in, its key, the entry of the outermost list it is in
    stack: list[tuple[Any, int, str, str, int | None]] = [(data, 0, "", "", None)]
    while stack:
        value, level, table, key, entry = stack.pop()
        if level > MAX_TOML_DEPTH:
            raise InputError(source, "", f"nested too deeply (at most {MAX_TOML_DEPTH} levels)")
        if isinstance(value, dict):
            inner = f"{table}.{key}" if table and key else (table or key)
            stack.extend((v, level + 1, inner, str(k), entry) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((v, level + 1, table, key, entry or k + 1) for k, v in enumerate(value))
        elif isinstance(value, int) and not isinstance(value, bool):
            problem = _integer_problem(value)
            if problem is not None:
                where = f"entry {entry}: " if entry is not None else ""
                raise InputError(source, f"[{table}] {key}" if table else key, where + problem)

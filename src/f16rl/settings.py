"""One settings loader: TOML files to frozen dataclasses, checked once, one message format.

Every study's settings file passes here (the learning config, the paper settings, the
pendulum config, the adaptation scenarios, the validation / held-out task files, the
classical design): the file read (:func:`read_toml`, :func:`package_toml`, :func:`parse_toml`)
and the checks of its tables (:class:`Where`, the value specs :class:`Int`, :class:`Num`,
:class:`Bool`, :class:`Str`, :class:`Names`, :class:`Ints`, :class:`Pair`, and
:func:`load_dataclass`, a frozen dataclass from a table).

Every mistake is an :class:`f16rl.errors.ConfigError` of one line, in one format::

    <file>: [<section>] <key>: <reason>
    <file>: <key>: <reason>                      (a top-level key)
    <file>: <reason>                             (the file itself)

with ``<reason>`` ``expected <what>, got <value>`` (wrong type, bool given for a number, out
of range), ``unknown key; allowed: ...``, ``missing`` or a study's own rule. A value that is
not read from a file (a command-line flag) is checked by :func:`check_value` with the same
reason: ``--runs: expected an integer in [1, 100], got 0``.

The file read is guarded: regular files only (not a folder, a FIFO or /dev/zero), at most
:data:`MAX_BYTES`, UTF-8 text, valid TOML, nested at most :data:`MAX_DEPTH` deep (a deeply
nested file would otherwise end in a RecursionError); each gives the one-line ConfigError.
"""

from __future__ import annotations

import math
import os
import stat
import tomllib
from dataclasses import MISSING, dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from f16rl.errors import ConfigError

#: a settings file is a few kB; anything past this is not one (and /dev/zero never ends)
MAX_BYTES = 1 << 20
#: tables and arrays nested deeper than this are not settings (the deepest of ours: 4)
MAX_DEPTH = 32


# -- where a value is, and the one message format ------------------------------------------

@dataclass(frozen=True)
class Where:
    """A place in a settings document: the file (its path or label) and the section (the
    dotted table path, "" at the top level)."""

    file: str
    section: str = ""

    def at(self, name: str) -> Where:
        """The sub-section ``name`` of this section."""
        return Where(self.file, f"{self.section}.{name}" if self.section else str(name))

    def message(self, key: str, reason: str) -> str:
        head = f"{self.file}: [{self.section}]" if self.section else f"{self.file}:"
        if key:
            head = f"{head} {key}:"
        elif self.section:
            head += ":"
        return " ".join(f"{head} {reason}".split("\n"))

    def error(self, key: str, reason: str) -> ConfigError:
        """The ConfigError of ``key`` in this section (``key`` "": the section itself)."""
        return ConfigError(self.message(key, reason))


def _got(v) -> str:
    r = repr(v)
    return r if len(r) <= 80 else r[:77] + "..."


def _num_text(x) -> str:
    return repr(x) if isinstance(x, float) else str(x)


# -- value specs ----------------------------------------------------------------------------

class Spec:
    """What a value must be: :meth:`describe` says it ("an integer in [1, 100]"),
    :meth:`check` returns the value (converted) or raises the one-line ConfigError."""

    def describe(self) -> str:  # pragma: no cover - every spec overrides it
        raise NotImplementedError

    def accepts(self, v) -> bool:  # pragma: no cover
        raise NotImplementedError

    def convert(self, v):
        return v

    def check(self, where: Where, key: str, v):
        if not self.accepts(v):
            raise where.error(key, f"expected {self.describe()}, got {_got(v)}")
        return self.convert(v)


def _range_text(lo, hi, lo_open: bool = False, hi_open: bool = False) -> str:
    if lo is None and hi is None:
        return ""
    if hi is None:
        return f" {'>' if lo_open else '>='} {_num_text(lo)}"
    if lo is None:
        return f" {'<' if hi_open else '<='} {_num_text(hi)}"
    return f" in {'(' if lo_open else '['}{_num_text(lo)}, {_num_text(hi)}{')' if hi_open else ']'}"


def is_int(v) -> bool:
    """An integer, and not a bool (True is an int in Python; never a count here)."""
    return isinstance(v, int) and not isinstance(v, bool)


def is_number(v) -> bool:
    """A finite int or float, and not a bool."""
    if is_int(v):  # (math.isfinite would overflow on a huge TOML integer)
        return -1e308 <= v <= 1e308
    return isinstance(v, float) and math.isfinite(v)


@dataclass(frozen=True)
class Int(Spec):
    lo: int | None = None
    hi: int | None = None
    odd: bool = False

    def describe(self) -> str:
        return f"{'an odd integer' if self.odd else 'an integer'}{_range_text(self.lo, self.hi)}"

    def accepts(self, v) -> bool:
        return (is_int(v) and (self.lo is None or v >= self.lo) and (self.hi is None or v <= self.hi)
                and (not self.odd or v % 2 == 1))

    def convert(self, v) -> int:
        return int(v)


@dataclass(frozen=True)
class Num(Spec):
    """A finite number (an int is taken as a float); ``lo_open`` / ``hi_open``: the bound excluded."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def describe(self) -> str:
        rng = _range_text(self.lo, self.hi, self.lo_open, self.hi_open)
        return f"a number{rng}" if rng else "a finite number"

    def accepts(self, v) -> bool:
        if not is_number(v):
            return False
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return False
        return self.hi is None or not (v > self.hi or (self.hi_open and v == self.hi))

    def convert(self, v) -> float:
        return float(v)


@dataclass(frozen=True)
class Bool(Spec):
    def describe(self) -> str:
        return "true or false"

    def accepts(self, v) -> bool:
        return isinstance(v, bool)


@dataclass(frozen=True)
class Str(Spec):
    """A string; ``choices``: one of them; ``min_len`` / ``max_len``: its length."""

    choices: tuple[str, ...] = ()
    min_len: int = 0
    max_len: int | None = None

    def describe(self) -> str:
        if self.choices:
            return f"one of {', '.join(self.choices)}"
        if self.max_len is not None:
            return f"a string of {self.min_len} to {self.max_len} characters"
        return "a non-empty string" if self.min_len else "a string"

    def accepts(self, v) -> bool:
        if not isinstance(v, str):
            return False
        if self.choices:
            return v in self.choices
        return len(v) >= self.min_len and (self.max_len is None or len(v) <= self.max_len)


@dataclass(frozen=True)
class PlainName(Spec):
    """A name that becomes part of a folder name: letters, digits, ``. _ + -``, no leading dot
    (a hidden folder), 1 to ``max_len`` characters (the run-id rule of resume accepts it)."""

    max_len: int = 64

    def describe(self) -> str:
        return f"a plain name of 1 to {self.max_len} letters, digits, '.', '_', '+' or '-', not starting with a dot"

    def accepts(self, v) -> bool:
        import re

        return isinstance(v, str) and re.fullmatch(r"[A-Za-z0-9_+-][A-Za-z0-9._+-]*", v) is not None \
            and len(v) <= self.max_len


@dataclass(frozen=True)
class Names(Spec):
    """A list of names (strings), each one of ``choices`` if given, none twice if ``unique``."""

    choices: tuple[str, ...] = ()
    unique: bool = True
    nonempty: bool = False

    def describe(self) -> str:
        what = f"names of {', '.join(self.choices)}" if self.choices else "names"
        return (f"a {'non-empty ' if self.nonempty else ''}list of {what}"
                + (", none twice" if self.unique else ""))

    def accepts(self, v) -> bool:
        return (isinstance(v, (list, tuple)) and all(isinstance(x, str) for x in v)
                and (not self.choices or all(x in self.choices for x in v))
                and (not self.unique or len(set(v)) == len(v)) and (bool(v) or not self.nonempty))

    def check(self, where: Where, key: str, v):
        if isinstance(v, (list, tuple)) and all(isinstance(x, str) for x in v):
            for i, x in enumerate(v):  # the reason names the entry that is wrong
                if self.choices and x not in self.choices:
                    raise where.error(key, f"expected each name one of {', '.join(self.choices)}, got {_got(x)}")
                if self.unique and x in v[:i]:
                    raise where.error(key, f"expected each name once, got {_got(x)} twice")
        return super().check(where, key, v)

    def convert(self, v) -> tuple[str, ...]:
        return tuple(v)


@dataclass(frozen=True)
class Ints(Spec):
    """A list of integers, each as ``item`` says."""

    item: Int = Int()
    unique: bool = False
    nonempty: bool = False

    def describe(self) -> str:
        each = self.item.describe().removeprefix("an ")
        return (f"a {'non-empty ' if self.nonempty else ''}list of {each.replace('integer', 'integers', 1)}"
                + (", none twice" if self.unique else ""))

    def accepts(self, v) -> bool:
        return (isinstance(v, (list, tuple)) and all(self.item.accepts(x) for x in v)
                and (not self.unique or len(set(v)) == len(v)) and (bool(v) or not self.nonempty))

    def convert(self, v) -> tuple[int, ...]:
        return tuple(int(x) for x in v)


@dataclass(frozen=True)
class Pair(Spec):
    """``[initial, minimum]``: two numbers with ``lo <= minimum <= initial <= hi``."""

    lo: float = 0.0
    hi: float = 1.0

    def describe(self) -> str:
        return f"[initial, minimum], numbers with {_num_text(self.lo)} <= minimum <= initial <= {_num_text(self.hi)}"

    def accepts(self, v) -> bool:
        return (isinstance(v, (list, tuple)) and len(v) == 2 and all(is_number(x) for x in v)
                and self.lo <= v[1] <= v[0] <= self.hi)

    def convert(self, v) -> tuple[float, float]:
        return float(v[0]), float(v[1])


@dataclass(frozen=True)
class Table(Spec):
    def describe(self) -> str:
        return "a table"

    def accepts(self, v) -> bool:
        return isinstance(v, dict)


TABLE = Table()


def check_value(spec: Spec, value, what: str):
    """``value`` checked against ``spec`` outside a file (a command-line flag ``what``):
    ConfigError ``"<what>: expected ..., got ..."``."""
    if not spec.accepts(value):
        raise ConfigError(f"{what}: expected {spec.describe()}, got {_got(value)}")
    return spec.convert(value)


# -- tables ---------------------------------------------------------------------------------

def check_keys(where: Where, table: Mapping, allowed, required=()) -> None:
    """Unknown keys (``"[section] k: unknown key; allowed: ..."``) and missing ones."""
    allowed = tuple(allowed)
    for k in table:
        if k not in allowed:
            raise where.error(k, f"unknown key; allowed: {', '.join(allowed) or '(none)'}")
    for k in required:
        if k not in table:
            raise where.error(k, "missing")


def table(where: Where, raw: Mapping, key: str, required: bool = True) -> dict:
    """The sub-table ``key`` of ``raw`` (``{}`` if absent and not ``required``)."""
    if key not in raw:
        if required:
            raise where.error(key, "missing")
        return {}
    return TABLE.check(where, key, raw[key])


def value(where: Where, raw: Mapping, key: str, spec: Spec, default: Any = MISSING):
    """``raw[key]`` checked by ``spec``; ``default`` if absent (no default: ``missing``)."""
    if key not in raw:
        if default is MISSING:
            raise where.error(key, "missing")
        return default
    return spec.check(where, key, raw[key])


def document(where: Where, raw) -> dict:
    """A whole document (or a dict from elsewhere: run.json's settings) as a table."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{where.file}: expected a table, got {type(raw).__name__}")
    return raw


def load_dataclass(cls, where: Where, raw: Mapping, specs: Mapping[str, Spec], **given):
    """An instance of the frozen dataclass ``cls`` from table ``raw``: its keys are the
    ``specs``' (unknown keys refused), each checked by its spec; a field without a default is
    required; ``given``: fields set by the caller (not read from the table)."""
    check_keys(where, raw, specs)
    kw = dict(given)
    for f in fields(cls):
        if f.name in given or f.name not in specs:
            continue
        required = f.default is MISSING and f.default_factory is MISSING
        if f.name in raw:
            kw[f.name] = specs[f.name].check(where, f.name, raw[f.name])
        elif required:
            raise where.error(f.name, "missing")
    return cls(**kw)


# -- files ----------------------------------------------------------------------------------

def read_text(path: str | os.PathLike, what: str) -> str:
    """The text of a settings file: ConfigError (one line) if it cannot be read, is not a
    regular file, is larger than MAX_BYTES or is not UTF-8 text."""
    p = Path(path)
    try:
        st = p.stat()
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"{p}: cannot read {what}: not a regular file")
        with open(p, "rb") as fh:
            data = fh.read(MAX_BYTES + 1)
    except ConfigError:  # (a ValueError too: not the NUL-byte case below)
        raise
    except FileNotFoundError:
        raise ConfigError(f"{p}: cannot read {what}: no such file") from None
    except ValueError as exc:  # e.g. a NUL byte in the path
        raise ConfigError(f"{str(p)!r}: cannot read {what}: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read {what}: {exc.strerror or exc}") from None
    if len(data) > MAX_BYTES:
        raise ConfigError(f"{p}: {what} is larger than {MAX_BYTES} bytes: not a settings file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: {what} is not UTF-8 text (byte {exc.start})") from None


def _too_deep(obj) -> str | None:
    """The dotted key of the first value nested deeper than MAX_DEPTH in ``obj``, None if none
    is (iterative: no recursion limit)."""
    stack = [(obj, 0, "")]
    while stack:
        node, d, key = stack.pop()
        if isinstance(node, dict):
            children = ((f"{key}.{k}" if key else str(k), c) for k, c in node.items())
        elif isinstance(node, list):
            children = ((f"{key}[{i}]", c) for i, c in enumerate(node))
        else:
            continue
        if d + 1 > MAX_DEPTH:
            return key
        stack.extend((c, d + 1, k) for k, c in children)
    return None


def parse_toml(text: str, source: str, what: str = "settings") -> dict:
    """A TOML document from its text; ConfigError (one line, naming ``source``) if it is not
    valid TOML or nests deeper than MAX_DEPTH."""
    deep = f"{what} nests tables or arrays more than {MAX_DEPTH} deep: not a settings file"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: {what} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{source}: {deep}") from None
    except ValueError as exc:  # not a TOMLDecodeError: an integer of more than 4300 digits
        raise ConfigError(f"{source}: {what} is not valid TOML: {str(exc).split(';')[0]}") from None
    key = _too_deep(data)
    if key is not None:
        raise ConfigError(f"{source}: {key.split('[')[0].split('.')[0]}: {deep} (at {key[:60]})")
    return data


def read_toml(path: str | os.PathLike, what: str = "settings") -> dict:
    """A settings file as a dict (:func:`read_text`, :func:`parse_toml`)."""
    return parse_toml(read_text(path, what), str(path), what)


def package_text(resource: str) -> str:
    """The text of a packaged file, ``resource`` relative to the f16rl package (``data/x.toml``)."""
    return resources.files("f16rl").joinpath(resource).read_text(encoding="utf-8")


def package_toml(resource: str, what: str = "settings") -> dict:
    """A packaged TOML file (``data/x.toml``) as a dict."""
    return parse_toml(package_text(resource), Path(resource).name, what)


def load_toml(path: str | os.PathLike | None, resource: str, what: str = "settings") -> tuple[dict, str]:
    """(document, source label) of ``path``, or of the packaged ``resource`` if ``path`` is None."""
    if path is None:
        return package_toml(resource, what), Path(resource).name
    return read_toml(path, what), str(path)

"""Parameter tables: every parameter of a node in one place, checked without ROS.

A node's table is a tuple of ``Param``: name, default, description (with the unit and the paper
symbol), bounds or choices, and whether it may change while the node runs. The node declares
the table (``puma_osc.ros.node.declare_table``) and builds a frozen configuration from the
checked values; test_node_params.py compares every table with its YAML in config/.

Conventions (one spelling per idea): times end in ``_s`` [s], rates in ``_hz`` [Hz], angles
given in degrees in ``_deg``; the clock mode is ``clock_mode`` in every node.
"""

from dataclasses import dataclass

from puma_osc.core.checks import check_number, range_text
from puma_osc.core.errors import ConfigError

KINDS = ('float', 'int', 'bool', 'str', 'float_list', 'int_list', 'str_list')


@dataclass(frozen=True)
class Param:
    """One parameter of a node.

    Attributes:
        name: the ROS parameter name.
        default: its value when nothing overrides it (mirrored in config/<node>.yaml).
        description: what it is, with its unit in brackets and the paper's symbol if any.
        kind: one of KINDS; 'float' accepts an integer (YAML writes 2 for 2.0).
        lo, hi: inclusive bounds of a number (None: unbounded); for lists, of each entry.
        choices: the allowed values of a 'str' parameter.
        live: True if a change at run time takes effect (``ros2 param set``); False makes the
            parameter read-only, so a change is refused instead of silently ignored.
        size: the required length of a list (None: any length).
    """

    name: str
    default: object
    description: str
    kind: str = 'float'
    lo: 'float | None' = None
    hi: 'float | None' = None
    choices: 'tuple | None' = None
    live: bool = False
    size: 'int | None' = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ConfigError(f'{self.name}: kind must be one of {KINDS}, got {self.kind!r}')
        if self.default is not None:
            self.check(self.default)

    def _number(self, value, integer: bool):
        return check_number(self.name, value, integer, self.lo, self.hi)

    def _range(self) -> str:
        return range_text(self.lo, self.hi)

    def check(self, value):
        """The value in its canonical Python type (float, int, bool, str, list), or
        ConfigError saying what was expected."""
        kind = self.kind
        if kind in ('float', 'int'):
            return self._number(value, kind == 'int')
        if kind == 'bool':
            if not isinstance(value, bool):
                raise ConfigError(f'{self.name}: expected true or false, got {value!r}')
            return value
        if kind == 'str':
            if not isinstance(value, str):
                raise ConfigError(f'{self.name}: expected a string, got {value!r}')
            if self.choices is not None and value not in self.choices:
                raise ConfigError(f'{self.name}: expected one of {list(self.choices)}, got '
                                  f'{value!r}')
            return value
        items = list(value) if isinstance(value, (list, tuple)) or hasattr(value, 'tolist') \
            else None
        if items is None:
            raise ConfigError(f'{self.name}: expected a list, got {value!r}')
        if self.size is not None and len(items) != self.size:
            raise ConfigError(f'{self.name}: expected {self.size} values, got {value!r}')
        if kind == 'str_list':
            if not all(isinstance(v, str) for v in items):
                raise ConfigError(f'{self.name}: expected a list of strings, got {value!r}')
            return list(items)
        return [self._number(v, kind == 'int_list') for v in items]


def table_names(table) -> list:
    """The names of a table, checked to be unique."""
    names = [p.name for p in table]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f'parameter table: names given twice: {twice}')
    return names


def defaults(table) -> dict:
    """``{name: default}`` of a table."""
    return {p.name: p.default for p in table}


def check_values(table, values: dict) -> dict:
    """Every value of ``values`` (name -> raw value) checked against its Param; unknown names
    and missing ones are errors. Returns ``{name: canonical value}``."""
    names = table_names(table)
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ConfigError(f'unknown parameter(s) {unknown}; expected some of {names}')
    missing = [n for n in names if n not in values]
    if missing:
        raise ConfigError(f'missing parameter(s) {missing}')
    by_name = {p.name: p for p in table}
    return {n: by_name[n].check(values[n]) for n in names}


def closest_name(name: str, names) -> 'str | None':
    """A known name that ``name`` is probably a misspelling of (shares its longest part), or
    None. Used to say 'did you mean' for an unknown override."""
    parts = [p for p in name.split('_') if len(p) > 2]
    best, score = None, 0
    for candidate in names:
        s = sum(1 for p in parts if p in candidate.split('_'))
        if s > score:
            best, score = candidate, s
    return best


def _shown(value) -> str:
    return repr(value) if isinstance(value, str) else str(value)


def describe(p: Param, symbol: str = '') -> str:
    """One parameter for a reader: name, kind, default, bounds or choices, read-only or live,
    its symbol (the paper's or the plant model's) if given, and its description (unit in
    brackets)."""
    limits = ''
    if p.choices:
        limits = f', one of {list(p.choices)}'
    elif p.lo is not None or p.hi is not None:
        limits = f', {p._range().strip()}'
    size = f', {p.size} values' if p.size is not None else ''
    mode = 'live' if p.live else 'read-only'
    sym = f'; symbol {symbol}' if symbol else ''
    return f'  {p.name} ({p.kind}{size}, default {_shown(p.default)}{limits}; {mode}{sym})\n' \
           f'      {p.description}'


def help_text(node: str, summary: str, table, symbols=None) -> str:
    """What ``<node> --help`` prints: usage, what the node is, and every parameter
    (``symbols``: {name: symbol} of those that have one)."""
    lines = [f'usage: {node} [--ros-args [-p NAME:=VALUE ...] [--params-file FILE]]', '',
             summary.strip(), '', f'parameters ({len(table)}; read-only ones are set at '
             'start, live ones also with `ros2 param set`):']
    lines += [describe(p, (symbols or {}).get(p.name, '')) for p in table]
    return '\n'.join(lines) + '\n'


def values_line(values: dict) -> str:
    """``name=value, ...`` of a node's effective parameters, in table order (one log line)."""
    return ', '.join(f'{k}={_shown(v)}' for k, v in values.items())


def changes_line(before: dict, after: dict) -> str:
    """``name: old -> new, ...`` of the parameters whose value changed."""
    return ', '.join(f'{k}: {_shown(before.get(k))} -> {_shown(v)}' for k, v in after.items()
                     if before.get(k) != v)

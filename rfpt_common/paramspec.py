"""One declaration per parameter: type, default, unit, range, description.

The same :class:`ParamSpec` table drives the ROS parameter descriptors of the nodes, the YAML files
in ``config/``, the ``--set NAME=VALUE`` option of the command-line tools, and the parameter tables
in the docs (house rule 2). This module is plain Python (no rclpy).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping


class ParamError(ValueError):
    """A parameter value was rejected; the message names the parameter and the valid range."""

    def __init__(self, name: str, reason: str):
        super().__init__(f"parameter '{name}': {reason}")
        self.name = name
        self.reason = reason

    def __reduce__(self):
        # rebuilt from (name, reason): an error raised in a worker process reaches the parent
        return (ParamError, (self.name, self.reason))


_TYPE_NAMES = {bool: 'bool', int: 'int', float: 'float', str: 'str'}


@dataclass(frozen=True)
class ParamSpec:
    """Declaration of one parameter.

    Parameters
    ----------
    name : str
        Parameter name, with the unit in it where it has one (``inertia_kg_m2``).
    type : type
        One of ``bool``, ``int``, ``float``, ``str``.
    default : Any
        Default (nominal) value.
    unit : str
        Unit in words, ``''`` for dimensionless.
    description : str
        One sentence, shown in descriptors and docs.
    min, max : float, optional
        Inclusive numeric range.
    choices : tuple, optional
        Allowed values (strings, or numbers such as ``B_c = ±1``).
    read_only : bool
        Structural: fixed once the node is constructed (model orders, period).
    exclusive_min : bool
        ``min`` itself is not allowed (e.g. strictly positive values).
    paper : Any, optional
        The value of the paper's published configuration where the project's default differs
        from it (``None``: the default is the paper's value, or the paper has no such setting and
        the default reproduces it). Drives ``config/paper.yaml``.
    """

    name: str
    type: type
    default: Any
    unit: str
    description: str
    min: float | None = None
    max: float | None = None
    choices: tuple | None = None
    read_only: bool = False
    exclusive_min: bool = False
    paper: Any = None

    def range_text(self) -> str:
        """Human-readable valid range, used in error messages and docs."""
        if self.choices is not None:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if self.type is bool:
            return 'true or false'
        if self.type is str:
            return 'any string'
        lo = '-inf' if self.min is None else repr(self.min)
        hi = 'inf' if self.max is None else repr(self.max)
        left = '(' if (self.exclusive_min or self.min is None) else '['
        return f"{_TYPE_NAMES[self.type]} in {left}{lo}, {hi}]"

    def coerce(self, value: Any) -> Any:
        """Validate ``value`` and return it converted to the declared type.

        Ints are accepted for float parameters; strings are parsed (command line); numpy scalars
        (``np.float64``, ``np.int64``, ``np.bool_``: what sweeps and fits produce) count as the
        Python value they hold. Booleans are never accepted as numbers and numbers never as booleans.

        Raises
        ------
        ParamError
            Wrong type, not finite, outside the range, or not one of the choices.
        """
        v = value
        if type(v).__module__ == 'numpy' and getattr(v, 'ndim', None) == 0:
            v = v.item()
        if isinstance(v, str) and self.type is not str:
            v = _parse_text(self, v)
        if self.type is bool:
            if not isinstance(v, bool):
                raise ParamError(self.name, f"expected bool, got {type(value).__name__} {value!r}")
        elif self.type is int:
            if isinstance(v, bool) or not isinstance(v, int):
                if isinstance(v, float) and v.is_integer():
                    v = int(v)
                else:
                    raise ParamError(self.name, f"expected int ({self.range_text()}), got {value!r}")
        elif self.type is float:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ParamError(self.name, f"expected float ({self.range_text()}), got {value!r}")
            v = float(v)
            if not math.isfinite(v):
                raise ParamError(self.name, f"must be finite ({self.range_text()}), got {value!r}")
        elif self.type is str:
            if not isinstance(v, str):
                raise ParamError(self.name, f"expected str ({self.range_text()}), got {value!r}")
        if self.choices is not None:
            if v not in self.choices:
                raise ParamError(self.name, f"{value!r} is not {self.range_text()}")
            return v
        if self.type in (int, float):
            below = self.min is not None and (v <= self.min if self.exclusive_min else v < self.min)
            above = self.max is not None and v > self.max
            if below or above:
                raise ParamError(self.name, f"{value!r} is outside {self.range_text()}")
        return v


def _parse_text(spec: ParamSpec, text: str) -> Any:
    t = text.strip()
    if spec.type is bool:
        low = t.lower()
        if low in ('true', '1', 'yes', 'on'):
            return True
        if low in ('false', '0', 'no', 'off'):
            return False
        raise ParamError(spec.name, f"expected true/false, got {text!r}")
    try:
        if spec.type is int:
            f = float(t)
            if not f.is_integer():
                raise ValueError
            return int(f)
        return float(t)
    except ValueError:
        raise ParamError(spec.name, f"expected {_TYPE_NAMES[spec.type]} ({spec.range_text()}), "
                         f"got {text!r}") from None


@dataclass
class ParamTable:
    """An ordered set of :class:`ParamSpec` with validation of whole configurations.

    Parameters
    ----------
    title : str
        What the table configures (used in docs).
    specs : iterable of ParamSpec
        The declarations; names must be unique.
    checks : iterable of callable, optional
        Cross-parameter checks ``f(values: dict) -> str | None`` returning a reason to reject.
    """

    title: str
    specs: Iterable[ParamSpec]
    checks: Iterable = field(default_factory=tuple)

    def __post_init__(self):
        self.specs = tuple(self.specs)
        self.checks = tuple(self.checks)
        self.by_name = {}
        for s in self.specs:
            if s.name in self.by_name:
                raise ValueError(f"duplicate parameter {s.name}")
            if s.type not in _TYPE_NAMES:
                raise ValueError(f"{s.name}: unsupported type {s.type}")
            s.coerce(s.default)  # a default outside its own range is a programming error
            if s.paper is not None:
                s.coerce(s.paper)
            self.by_name[s.name] = s

    def __contains__(self, name: str) -> bool:
        return name in self.by_name

    def __getitem__(self, name: str) -> ParamSpec:
        return self.by_name[name]

    def names(self) -> list[str]:
        """Parameter names in declaration order."""
        return [s.name for s in self.specs]

    def defaults(self) -> dict:
        """The nominal configuration."""
        return {s.name: s.default for s in self.specs}

    def paper_values(self) -> dict:
        """The paper's published configuration (the defaults where the paper has no other value)."""
        return {s.name: (s.default if s.paper is None else s.paper) for s in self.specs}

    def validate(self, values: Mapping[str, Any], base: Mapping[str, Any] | None = None) -> dict:
        """Validate a (partial) configuration on top of ``base`` (defaults when None).

        Returns
        -------
        dict
            The complete, coerced configuration.

        Raises
        ------
        ParamError
            Unknown name, bad value, or a failed cross-parameter check. Nothing is changed.
        """
        out = dict(self.defaults() if base is None else base)
        for name, value in values.items():
            if name not in self.by_name:
                raise ParamError(name, f"unknown parameter of {self.title}")
            out[name] = self.by_name[name].coerce(value)
        for check in self.checks:
            reason = check(out)
            if reason:
                raise ParamError(reason.split(':', 1)[0], reason.split(':', 1)[-1].strip())
        return out

    def validate_change(self, changes: Mapping[str, Any], current: Mapping[str, Any]) -> dict:
        """Validate a runtime change of a running configuration ``current``: the one read-only rule.

        A read-only (structural) parameter may be "changed" to the value it has (a no-op, so a
        whole parameter file can be re-applied); any other value is refused. Everything else as
        :meth:`validate` on top of ``current``.

        Returns
        -------
        dict
            The complete, coerced new configuration.

        Raises
        ------
        ParamError
            Unknown name, bad value, a read-only parameter changed, or a failed cross-parameter
            check. Nothing is changed.
        """
        for name, value in changes.items():
            spec = self.by_name.get(name)
            if spec is not None and spec.read_only and spec.coerce(value) != current[name]:
                raise ParamError(name, 'read-only (structural); set it at start-up')
        return self.validate(changes, base=current)


def node_section_key(node_name: str, namespace: str = '') -> str:
    """Section key of a ROS 2 parameter file for a node: ``/**/name``, or ``/ns/name``.

    ``/**/controller`` applies to a node named ``controller`` under any namespace (rcl's
    wildcard: ``/**`` matches any number of namespace tokens), so the shipped files work for
    ``/controller`` and ``/bench2/controller`` alike; with ``namespace`` the key is that
    node's fully qualified name.
    """
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    return f'{ns}/{node_name}' if ns else f'/**/{node_name}'


def _section_matches(key: str, node_name: str, namespace: str | None) -> bool:
    """Does a parameter-file section key apply to ``node_name`` (rcl's wildcard rules)?

    ``namespace`` None: any namespace (the caller does not know it), so ``name``,
    ``/name``, ``/**/name`` and ``/<ns>/name`` all match; with a namespace, only keys that
    rcl would apply to ``<namespace>/<name>``.
    """
    if key == '/**':
        return True
    if namespace is None:
        return key.rstrip('/').rsplit('/', 1)[-1] == node_name
    fqn = ('/' + namespace.strip('/') if namespace.strip('/') else '') + '/' + node_name
    return _wildcard_match(key if key.startswith('/') else '/' + key, fqn)


def _wildcard_match(pattern: str, fqn: str) -> bool:
    """rcl wildcard match of a section key against a fully qualified node name."""
    p_tokens = pattern.strip('/').split('/')
    n_tokens = fqn.strip('/').split('/')

    def match(i: int, j: int) -> bool:
        if i == len(p_tokens):
            return j == len(n_tokens)
        if p_tokens[i] == '**':
            return any(match(i + 1, k) for k in range(j, len(n_tokens) + 1))
        if j == len(n_tokens):
            return False
        return (p_tokens[i] == '*' or p_tokens[i] == n_tokens[j]) and match(i + 1, j + 1)

    return match(0, 0)


def load_ros_params_yaml(path: str, node_names: Iterable[str], namespace: str | None = None) -> dict:
    """Read ``node: ros__parameters: {...}`` sections of a ROS 2 parameter file.

    Parameters
    ----------
    path : str
        YAML file in the ROS 2 parameter format. Section keys as rcl reads them: ``/**``,
        ``/**/controller`` (what ``config/*.yaml`` holds), ``controller`` and
        ``/ns/controller`` (older files and ``rfpt-param dump``).
    node_names : iterable of str
        Nodes whose parameters are wanted; their sections are merged in order.
    namespace : str, optional
        The nodes' namespace; None (default) takes a section for the node name under any
        namespace.

    Returns
    -------
    dict
        Parameter name → value (not yet validated).

    Raises
    ------
    ParamError
        The file is not a ROS parameter file.
    """
    import yaml  # local import: yaml is only needed on this path

    try:
        with open(path, encoding='utf-8') as fh:
            doc = yaml.safe_load(fh) or {}
    except OSError as exc:
        raise ParamError('params_file', f"cannot read {path}: {exc.strerror}") from None
    except (yaml.YAMLError, UnicodeDecodeError, ValueError) as exc:
        raise ParamError('params_file', f"{path} is not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(doc, dict):
        raise ParamError('params_file', f"{path}: top level must be a mapping of node names")
    out: dict = {}
    # the wildcard section first, then each node's sections in file order (later ones win)
    keys = ['/**'] if '/**' in doc else []
    for name in node_names:
        keys += [k for k in doc if isinstance(k, str) and k != '/**'
                 and _section_matches(k, name, namespace) and k not in keys]
    for key in keys:
        sec = doc[key]
        if not isinstance(sec, dict) or not isinstance(sec.get('ros__parameters'), dict):
            raise ParamError('params_file', f"{path}: section {key!r} needs 'ros__parameters'")
        out.update(sec['ros__parameters'])
    return out


def to_ros_params_yaml(node_name: str, table: ParamTable, values: Mapping[str, Any] | None = None,
                       namespace: str = '') -> str:
    """Render a table as a commented ROS 2 parameter file (what ``config/*.yaml`` holds).

    The section key is :func:`node_section_key` (``/**/<node_name>``: applies under any
    namespace); floats are always written with a decimal point (``5.0e-07``), so PyYAML
    (rclpy's ``parameter_dict_from_yaml_file``, ``ros2 param load``) and rcl both read a
    double.
    """
    lines = [f"# {table.title}. Generated from the parameter spec; edit values, not names.",
             "# Regenerate: python -m rfpt_tools.paramdocs --write-config",
             f"{node_section_key(node_name, namespace)}:", "  ros__parameters:"]
    return '\n'.join(lines) + '\n' + ros_params_lines(table, values)


def ros_params_lines(table: ParamTable, values: Mapping[str, Any] | None = None) -> str:
    """The commented ``name: value`` lines of ``table`` inside a ``ros__parameters`` block (the
    body of :func:`to_ros_params_yaml`; append it to a section to give one node a second table)."""
    vals = table.defaults() if values is None else values
    lines = []
    for s in table.specs:
        unit = f" [{s.unit}]" if s.unit else ''
        ro = ' (read-only)' if s.read_only else ''
        lines.append(f"    # {s.description}{unit}; {s.range_text()}{ro}")
        lines.append(f"    {s.name}: {_yaml_scalar(vals[s.name])}")
    return '\n'.join(lines) + '\n'


def _yaml_scalar(v: Any) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        # YAML 1.1 (PyYAML) reads '5e-07' as a string and '1e6' as a string; rcl reads both
        # as doubles. '5.0e-07', '.inf' and '.nan' are doubles to both.
        if v != v:
            return '.nan'
        if v in (float('inf'), float('-inf')):
            return '.inf' if v > 0 else '-.inf'
        r = repr(v)
        mantissa, e, exponent = r.partition('e')
        if '.' not in mantissa:
            mantissa += '.0'
        return mantissa + e + exponent
    if isinstance(v, str):
        return "'" + v.replace("'", "''") + "'"
    return repr(v)


def markdown_table(table: ParamTable) -> str:
    """A Markdown table of the specs, for docs/PARAMETERS.md."""
    rows = ['| name | type | default | unit | range | description |', '|---|---|---|---|---|---|']
    for s in table.specs:
        ro = ' (read-only)' if s.read_only else ''
        rows.append(f"| `{s.name}` | {_TYPE_NAMES[s.type]} | `{_yaml_scalar(s.default)}` | {s.unit} | "
                    f"{s.range_text()} | {s.description}{ro} |")
    return '\n'.join(rows) + '\n'

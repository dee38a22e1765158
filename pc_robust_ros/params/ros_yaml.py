"""ROS 2 parameter YAML, read as a node reads it: sections, flat dotted names, ROS types.

A parameter file maps node keys to a ``ros__parameters:`` map. Nested maps become
dotted names (``model.uncertainty.names``); values follow ROS typing rules: lists
are homogeneous (all strings, all doubles, ...), a plain ``1e2`` is a double, quoted
scalars are strings.

Node keys are matched as rcl matches them: a key is a fully qualified node name
(``pc_synthesis`` means ``/pc_synthesis``, a node in the root namespace) in which
``*`` stands for one name token and ``**`` for any number, so ``/**`` is every node
and ``/**/mc_synthesis`` a node named ``mc_synthesis`` in any namespace. Sections
are merged as rcl merges them (:func:`merge_sections`): one entry per node key, in
the order in which the keys first appear; the entries that match a node apply in that
order, so the key that first appears later wins (``-p`` is a ``/**`` entry). A
``ros2 param dump`` file (``/pc_synthesis:`` or ``pc_synthesis:``) is a parameter
file like any other; the parameters that belong to rclpy itself
(:data:`ROS_OWN`, ``qos_overrides.*``) are dropped.
"""

from __future__ import annotations

import re
import stat
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from pc_robust_ros.core.errors import PcRobustError

__all__ = ['ConfigError', 'WILDCARD', 'ROS_OWN', 'MAX_FILE_BYTES', 'MAX_DEPTH', 'Section',
           'Entry', 'read_text', 'read_sections', 'read_parameters', 'merge_sections',
           'check_not_dropped', 'command_line_sections', 'node_key_matches', 'applies',
           'is_ros_own', 'parse_ros_scalar']

WILDCARD = '/**'
#: Parameters every rclpy node has: they belong to rclpy, not to a node's settings.
ROS_OWN = frozenset({'use_sim_time', 'start_type_description_service'})


class ConfigError(PcRobustError, ValueError):
    """A model file or parameter set that is malformed; the message names the key."""


def is_ros_own(name: str) -> bool:
    """Return True for a parameter that rclpy declares itself (``use_sim_time``, ...)."""
    return name in ROS_OWN or name.startswith('qos_overrides.')


#: The largest parameter file read, in bytes: refused at once, before a byte is parsed.
#: A 50 MB file blocked a node's parameter service for 57 s; a 3.4 MB model file takes
#: 1.2-1.9 s here (libyaml, on a loaded 2-core machine); the F-16 model is 1.2 kB.
MAX_FILE_BYTES = 2 * 2**20
#: Nesting of maps and lists at most (the model's is 4): 3000 nested maps ended in
#: RecursionError, which took a node down.
MAX_DEPTH = 32

_BASE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


class _RosLoader(_BASE_LOADER):  # type: ignore[misc, valid-type]
    """YAML loader that types plain scalars as ROS does (``1e2`` is a double).

    A key given twice in one map is an error (PyYAML keeps the last one silently).
    """

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            line = key_node.start_mark.line + 1
            try:
                if key in seen:
                    raise ConfigError(f'line {line}: key {key!r} is given twice in one map '
                                      f'(first on line {seen[key]})')
            except TypeError:
                continue  # an unhashable key: the base class names it
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


# PyYAML follows YAML 1.1, where ``1.0e2`` (no exponent sign) is a string; ROS's
# parser reads it as a double. Quoted scalars stay strings, as in ROS.
_RosLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:\d+\.\d*|\.\d+|\d+)[eE][-+]?\d+$|^[-+]?(?:\d+\.\d*|\.\d+)$'),
    list('-+0123456789.'),
)


def _ros_type(key: str, value: Any) -> str:
    """Return the ROS parameter type of a YAML value, enforcing ROS's rules."""
    if value is None:
        raise ConfigError(f'{key}: has no value')
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    if isinstance(value, list):
        if not value:
            raise ConfigError(f'{key}: empty lists have no ROS type; remove the key '
                              'or give values')
        kinds = {_ros_type(key, v) for v in value}
        if any(k.endswith('_array') for k in kinds):
            raise ConfigError(f'{key}: nested lists are not ROS parameters')
        if len(kinds) != 1:
            raise ConfigError(f'{key}: list mixes {" and ".join(sorted(kinds))} values; ROS needs '
                              'one type (write 0.0, not 0, in a list of doubles)')
        return f'{kinds.pop()}_array'
    raise ConfigError(f'{key}: unsupported value {value!r}')


def _flatten(prefix: str, tree: Any, out: dict[str, Any]) -> None:
    if isinstance(tree, dict):
        for k, v in tree.items():
            if not isinstance(k, str) or not k:
                raise ConfigError(f'{prefix or "<root>"}: parameter names must be strings')
            _flatten(f'{prefix}.{k}' if prefix else k, v, out)
        return
    _ros_type(prefix, tree)
    out[prefix] = tree


def _tokens(name: str) -> list[str]:
    return [t for t in name.split('/') if t]


def _match(pattern: list[str], name: list[str]) -> bool:
    if not pattern:
        return not name
    head, rest = pattern[0], pattern[1:]
    if head == '**':
        return any(_match(rest, name[i:]) for i in range(len(name) + 1))
    if not name:
        return False
    return (head == '*' or head == name[0]) and _match(rest, name[1:])


def node_key_matches(key: str, node: str) -> bool:
    """Return True when a parameter-file node key applies to the node ``node``.

    ``node`` is a fully qualified name (``/robot1/mc_synthesis``); a name without a
    leading slash is in the root namespace, for the key as for the node.

    Examples
    --------
    >>> node_key_matches('/**/mc_synthesis', '/robot1/mc_synthesis')
    True
    >>> node_key_matches('mc_synthesis', '/robot1/mc_synthesis')
    False
    """
    return _match(_tokens(key), _tokens(node))


@dataclass(frozen=True)
class Section:
    """One node section of a parameter file: its key and its flat parameters."""

    path: Path
    key: str
    parameters: dict[str, Any]

    @property
    def wildcard(self) -> bool:
        """Return True when the key names no node (``/**``, ``/*``, ``/**/*``)."""
        return all(t in ('*', '**') for t in _tokens(self.key))


def read_text(path: Path, what: str = 'parameter file', limit: int = MAX_FILE_BYTES) -> str:
    """Return a text file's contents, or raise ConfigError naming the file.

    Only a regular file of at most ``limit`` bytes of UTF-8 is read (never a device,
    a directory or a pipe).
    """
    try:
        st = path.stat()
        if stat.S_ISDIR(st.st_mode):
            raise ConfigError(f'cannot read {what} {path}: it is a directory')
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f'cannot read {what} {path}: not a regular file')
        if st.st_size > limit:
            raise ConfigError(f'{what} {path} has {st.st_size:,} bytes, more than the limit '
                              f'of {limit:,}')
        with path.open('rb') as f:
            data = f.read(limit + 1)
    except OSError as exc:
        raise ConfigError(f'cannot read {what} {path}: {exc.strerror}') from None
    if len(data) > limit:
        raise ConfigError(f'{what} {path} has more than the limit of {limit:,} bytes')
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as exc:
        line = data.count(b'\n', 0, exc.start) + 1
        raise ConfigError(f'{what} {path} is not UTF-8 text: byte 0x{data[exc.start]:02x} on '
                          f'line {line}') from None


def _check_structure(text: str) -> None:
    """Refuse nesting deeper than MAX_DEPTH and YAML aliases, before anything is built."""
    depth = 0
    for event in yaml.parse(text, Loader=_BASE_LOADER):
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_DEPTH:
                raise ConfigError(f'line {event.start_mark.line + 1}: maps and lists nested '
                                  f'deeper than {MAX_DEPTH} levels')
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
        elif isinstance(event, yaml.AliasEvent):
            # An alias repeats a node: a few lines can expand to gigabytes.
            raise ConfigError(f'line {event.start_mark.line + 1}: YAML aliases (*{event.anchor})'
                              ' are not supported in parameter files')


def read_sections(path: str | Path) -> list[Section]:
    """Return the node sections of a ROS parameter file, in file order.

    Raises
    ------
    ConfigError
        If the file cannot be read or is not valid ROS parameter YAML (naming the
        file and the section or key), or is over the limits (:data:`MAX_FILE_BYTES`,
        :data:`MAX_DEPTH`, no aliases, no key twice in one map).
    """
    path = Path(path)
    text = read_text(path)
    try:
        _check_structure(text)
        doc = yaml.load(text, Loader=_RosLoader)  # noqa: S506 - safe subclass
    except ConfigError as exc:
        raise ConfigError(f'{path}: {exc}') from None
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML: {exc}') from None
    if not isinstance(doc, dict):
        raise ConfigError(f'{path}: expected node sections such as "/**:" at the top level')
    sections = []
    for name, body in doc.items():
        if not isinstance(body, dict) or 'ros__parameters' not in body:
            raise ConfigError(f'{path}: section {name!r} needs a "ros__parameters:" map')
        extra = set(body) - {'ros__parameters'}
        if extra:
            raise ConfigError(f'{path}: section {name!r} has unknown keys {sorted(extra)}')
        flat: dict[str, Any] = {}
        params = body['ros__parameters']
        if params is None:
            params = {}
        if not isinstance(params, dict):
            raise ConfigError(f'{path}: {name}.ros__parameters must be a map')
        _flatten('', params, flat)
        sections.append(Section(path, str(name),
                                {k: v for k, v in flat.items() if not is_ros_own(k)}))
    return sections


def command_line_sections(argv: Sequence[str]) -> list[Section]:
    """Return the sections of a node's command line, in order: ``--params-file`` and ``-p``.

    Only the ``--ros-args`` parts count. ``-p name:=value`` is a ``/**`` section;
    ``-p node:name:=value`` one for that node.

    Raises
    ------
    ConfigError
        If a parameter file is not valid ROS parameter YAML (naming it).
    """
    out: list[Section] = []
    ros, args = False, list(argv)
    i = 0
    while i < len(args):
        a = args[i]
        if a == '--ros-args':
            ros = True
        elif a == '--':
            ros = False
        elif ros and a == '--params-file' and i + 1 < len(args):
            out.extend(read_sections(args[i + 1]))
            i += 1
        elif ros and a in ('-p', '--param') and i + 1 < len(args):
            rule, _, text = args[i + 1].partition(':=')
            node, _, name = rule.rpartition(':')
            try:
                value = yaml.load(text, Loader=_RosLoader)  # noqa: S506 - safe subclass
                _ros_type(name, value)
            except (yaml.YAMLError, ConfigError):
                value = None
            if value is not None:
                out.append(Section(Path('-p'), node or WILDCARD, {name: value}))
            i += 1
        i += 1
    return out


def _fqn(node: str) -> str:
    return node if node.startswith('/') else '/' + node


def read_parameters(paths: str | Path | Sequence[str | Path], node: str | None = None, *,
                    any_namespace: bool = False) -> dict[str, Any]:
    """Read ROS parameter files and return the flat parameters a node would get.

    Parameters
    ----------
    paths
        One file or several, applied in order.
    node
        The node: a fully qualified name (``/robot1/mc_synthesis``) or a name
        (``mc_synthesis``: a root-namespace node, or with ``any_namespace`` a node of
        that name in any namespace). None reads the wildcard sections alone.
    any_namespace
        Match ``node`` in every namespace (the command line's ``--node NAME``).

    Returns
    -------
    dict
        Dotted parameter names to values: the wildcard sections of every file, then
        the sections that name the node (ROS precedence), rclpy's own parameters left out.

    Raises
    ------
    ConfigError
        If a file is not valid ROS parameter YAML.
    """
    merged: dict[str, Any] = {}
    for entry in merge_sections(_sections(paths)):
        if node is None:
            if entry.wildcard:
                merged.update(entry.parameters)
        elif applies(entry.key, node, any_namespace):
            merged.update(entry.parameters)
    return merged


@dataclass
class Entry:
    """One node key of rcl's merged parameters: where it first appeared, its values."""

    key: str
    parameters: dict[str, Any]
    origin: dict[str, Path]
    #: Values rcl drops: a later one of another ROS type than the one it keeps.
    dropped: list[tuple[str, Any, Path, Any, Path]]

    @property
    def wildcard(self) -> bool:
        """Return True when the key names no node (``/**``, ``/*``, ``/**/*``)."""
        return all(t in ('*', '**') for t in _tokens(self.key))


def merge_sections(sections: Sequence[Section]) -> list[Entry]:
    """Merge node sections as rcl does: one entry per node key, in order of first appearance.

    Measured with rcl (Jazzy) through rclpy's parameter overrides: a key that appears
    again (in the same file or a later one) updates its first entry, and a node gets
    the entries that match it in that order, so the key that *first appears* later
    wins, whatever the order of the values. ``-p`` is a ``/**`` entry. A later value
    of another ROS type than the one an entry holds (``order: 'five'`` after
    ``order: 5``) is dropped by rcl without a word; :attr:`Entry.dropped` records it.
    """
    entries: dict[str, Entry] = {}
    for s in sections:
        key = _fqn(s.key)
        e = entries.setdefault(key, Entry(key, {}, {}, []))
        for name, value in s.parameters.items():
            if name in e.parameters and _ros_type(name, value) != _ros_type(
                    name, e.parameters[name]):
                e.dropped.append((name, value, s.path, e.parameters[name], e.origin[name]))
                continue
            e.parameters[name] = value
            e.origin[name] = s.path
    return list(entries.values())


def check_not_dropped(sections: Sequence[Section], node: str) -> None:
    """Raise ConfigError when rcl drops a value for ``node`` (see :func:`merge_sections`).

    ``node`` is the node's fully qualified name.
    """
    for e in merge_sections(sections):
        if e.dropped and node_key_matches(e.key, node):
            name, value, path, kept, origin = e.dropped[0]
            raise ConfigError(
                f'{name}: {value!r} in {path} ({e.key}) is of another type than {kept!r} in '
                f'{origin}, the same section: ROS drops it without a word and would run '
                f'the node with {kept!r}; write a value of the same type')


def _sections(paths: str | Path | Sequence[str | Path]) -> list[Section]:
    files = [paths] if isinstance(paths, (str, Path)) else list(paths)
    return [s for f in files for s in read_sections(f)]


def applies(key: str, node: str, any_namespace: bool = True) -> bool:
    """Return True when a section key applies to ``node`` (see :func:`read_parameters`)."""
    if any_namespace and '/' not in node:
        # A node of that name in some namespace: the key's last token names it.
        tokens = _tokens(key)
        return bool(tokens) and tokens[-1] in (node, '*', '**')
    return node_key_matches(key, _fqn(node))


def parse_ros_scalar(text: str) -> Any:
    """Return a string typed as a plain ROS YAML scalar would be (``'1e-06'`` -> 1e-06).

    ROS tools that go through PyYAML (``ros2 param set``, ``ros2 param load``) send
    ``1e-06`` as a string; rcl reads the same text as a double.
    """
    try:
        value = yaml.load(text, Loader=_RosLoader)  # noqa: S506 - safe subclass
    except yaml.YAMLError:
        return text
    return value if isinstance(value, (bool, int, float)) else text

"""The checks YAML text passes before a typed load: bounded size, plain data, no repeated keys.

Drake's YAML loaders (``pydrake.common.yaml``, PyYAML underneath) expand aliases, accept any tag
as a variant and let a repeated key win silently. A config file here holds only plain numbers,
strings, lists and mappings, so :func:`check_yaml_text` composes the text with PyYAML's safe
composer (which builds the node graph without constructing any object and without expanding an
alias: an alias is the same node again) and refuses, naming the source, the line and the key:

- text that is not YAML (the parser's line and column and problem), or not UTF-8 text;
- an explicit tag outside YAML's core schema (``!!python/object``, ``!Variant``, ``!!binary``);
- a key that is not a plain name (``1: 2``), or a key repeated in one mapping;
- a plain number in a form only YAML 1.1 has, which PyYAML reads as a number but YAML 1.2 (and
  any other reader of the file) as a string or another number: digits grouped with ``_``
  (``1_0``), base 60 (``1:30``), binary (``0b11``), or a leading zero (``017``, octal 15 to PyYAML,
  17 to YAML 1.2);
- a plain number of more than :data:`MAX_NUMBER_CHARACTERS` characters;
- more than :data:`MAX_YAML_NODES` nodes once every alias is expanded (counted on the graph,
  without expanding: an alias bomb is refused in microseconds), nesting deeper than
  :data:`MAX_YAML_DEPTH`, a recursive alias, or more than :data:`MAX_YAML_CHARACTERS` of text.

:func:`check_yaml_data` then checks the parsed data against a config's dataclass (an unknown key,
a value of the wrong type, a number written as text that is not a plain number) before Drake's
typed load, whose own errors do not always name the key.
"""

import dataclasses
import re
import typing
from typing import Dict, List

import yaml

from auv_drake.model.validation import excerpt

#: Largest number of nodes (scalars, lists, mappings) of a config once aliases are expanded; the
#: paper scenario written out in full has about 600.
MAX_YAML_NODES = 100_000
#: Deepest nesting of lists and mappings (a scenario nests 5 deep).
MAX_YAML_DEPTH = 50
#: Longest config text, characters (the shipped scenarios are under 2 kB).
MAX_YAML_CHARACTERS = 1_000_000
_CORE = "tag:yaml.org,2002:"
#: The most characters a plain number may have (a longer integer would not convert to a float,
#: and Python refuses to read integers of more than 4300 digits).
MAX_NUMBER_CHARACTERS = 100
#: The tags a plain-data config may carry (explicitly or as the resolver's implicit ones).
_ALLOWED_TAGS = {_CORE + name for name in (
    "null", "bool", "int", "float", "str", "seq", "map", "merge", "timestamp")}


#: YAML 1.2's core-schema numbers (its int and float tags' patterns): what a plain number may be.
_YAML12_NUMBER = re.compile(
    r"[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+"
    r"|[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?"
    r"|[-+]?\.(inf|Inf|INF)|\.(nan|NaN|NAN)")
#: A PyYAML integer with a leading zero: octal to PyYAML (YAML 1.1), decimal to YAML 1.2.
_LEADING_ZERO = re.compile(r"[-+]?0[0-9]+")


def yaml11_number_problem(text: str):
    """Why the plain scalar ``text``, which PyYAML resolves to a number, is not a number YAML 1.2
    reads the same (a phrase), or None when it is."""
    if "_" in text:
        return "digits grouped with '_'"
    if ":" in text:
        return "base-60 notation"
    if _LEADING_ZERO.fullmatch(text):
        return "a leading zero (octal to YAML 1.1, decimal to YAML 1.2)"
    if not _YAML12_NUMBER.fullmatch(text):
        return "a notation only YAML 1.1 has"
    return None


#: A number written as a string where a number is expected (``1e3``, which PyYAML's YAML 1.1
#: resolver leaves a string, or a quoted ``"0.5"``): decimal digits, a point and an exponent, or
#: an infinity or NaN (which the range checks then name). Python's ``float`` also takes ``"1_0"``
#: and surrounding spaces; a config does not.
_NUMBER_TEXT = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?"
                          r"|[-+]?(inf|infinity|nan)", re.IGNORECASE)


def is_number_text(text) -> bool:
    """Whether the string ``text`` is a plain decimal number (see ``_NUMBER_TEXT``)."""
    return isinstance(text, str) and _NUMBER_TEXT.fullmatch(text) is not None


def is_integer_text(text) -> bool:
    """Whether the string ``text`` is a plain decimal integer (digits, an optional sign; Python's
    ``int`` also takes ``"1_0"`` and surrounding spaces)."""
    return isinstance(text, str) and re.fullmatch(r"[-+]?[0-9]+", text) is not None


def _tag_text(tag: str) -> str:
    return "!!" + tag[len(_CORE):] if tag.startswith(_CORE) else tag


def _line(node) -> int:
    return node.start_mark.line + 1


def _check_graph(root, source: str) -> None:
    """Walk the composed node graph once per node; raise ValueError on the first problem."""
    expanded_size = {}   # id(node) -> node count of its expansion
    in_progress = set()

    def size_of(node, path: str, depth: int) -> int:
        where = f"{source}, line {_line(node)}" + (f" (key {path!r})" if path else "")
        if id(node) in expanded_size:
            return expanded_size[id(node)]
        if id(node) in in_progress:
            raise ValueError(f"{where}: a recursive alias (a value that contains itself)")
        if depth > MAX_YAML_DEPTH:
            raise ValueError(f"{where}: nested deeper than {MAX_YAML_DEPTH} levels")
        if node.tag not in _ALLOWED_TAGS:
            raise ValueError(
                f"{where}: the tag {_tag_text(node.tag)!r} is not allowed (a config holds "
                "plain numbers, strings, lists and mappings)")
        if isinstance(node, yaml.ScalarNode) and node.style is None and \
                node.tag in (_CORE + "int", _CORE + "float"):
            if len(node.value) > MAX_NUMBER_CHARACTERS:
                raise ValueError(
                    f"{where}: the number {excerpt(node.value)} has {len(node.value)} "
                    f"characters (at most {MAX_NUMBER_CHARACTERS}; write a large number with an "
                    "exponent, e.g. 1e20)")
            problem = yaml11_number_problem(node.value)
            if problem:
                value = yaml.safe_load(node.value)
                raise ValueError(
                    f"{where}: the number {excerpt(node.value)} is written with {problem}, "
                    "which YAML 1.2 does not read as the number PyYAML does: write "
                    f"{value!r} for that number, or quote it for a string")
        in_progress.add(id(node))
        total = 1
        if isinstance(node, yaml.SequenceNode):
            for index, item in enumerate(node.value):
                total += size_of(item, f"{path}[{index}]", depth + 1)
                if total > MAX_YAML_NODES:
                    break
        elif isinstance(node, yaml.MappingNode):
            first_line = {}
            for key_node, value_node in node.value:
                if not isinstance(key_node, yaml.ScalarNode) or \
                        key_node.tag not in (_CORE + "str", _CORE + "merge"):
                    shown = (key_node.value if isinstance(key_node, yaml.ScalarNode)
                             else "a " + ("list" if isinstance(key_node, yaml.SequenceNode)
                                          else "mapping"))
                    raise ValueError(
                        f"{source}, line {_line(key_node)}: the key {excerpt(shown)} "
                        f"{'of ' + repr(path) + ' ' if path else ''}is not a name (keys are "
                        "names such as 'duration')")
                name = key_node.value
                child = f"{path}.{name}" if path else name
                if name in first_line and name != "<<":
                    raise ValueError(
                        f"{source}, line {_line(key_node)}: the key {child!r} is repeated "
                        f"(first at line {first_line[name]}); give each key once")
                first_line[name] = _line(key_node)
                total += 1 + size_of(value_node, child, depth + 1)
                if total > MAX_YAML_NODES:
                    break
        in_progress.discard(id(node))
        if total > MAX_YAML_NODES:
            raise ValueError(
                f"{where}: more than {MAX_YAML_NODES} values once its aliases are expanded "
                "(an alias bomb?); a config is a few hundred values")
        expanded_size[id(node)] = total
        return total

    size_of(root, "", 0)


def check_yaml_text(text, source: str = "<text>"):
    """Raise ValueError naming ``source`` (and the line) unless ``text`` is plain-data YAML
    within the bounds above (see the module docstring). ``text`` may be ``bytes`` (then it must
    be UTF-8). Returns the text as ``str``."""
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as error:
            raise ValueError(
                f"{source}: not a YAML text file (byte 0x{text[error.start]:02x} at offset "
                f"{error.start} is not UTF-8 text; is it a run's log.npz or another binary "
                "file?)") from None
    if "\0" in text:
        raise ValueError(f"{source}: not a YAML text file (it holds NUL bytes)")
    if len(text) > MAX_YAML_CHARACTERS:
        raise ValueError(f"{source}: {len(text)} characters, more than a config's "
                         f"{MAX_YAML_CHARACTERS}")
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        where = f", line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = " ".join(part for part in (error.context, error.problem) if part)
        raise ValueError(f"{source}{where}: not valid YAML: {problem}") from None
    except yaml.YAMLError as error:
        raise ValueError(f"{source}: not valid YAML: {excerpt(str(error))}") from None
    except RecursionError:
        raise ValueError(f"{source}: nested too deeply to be a config") from None
    if root is not None:
        _check_graph(root, source)
    return text


def is_empty_yaml(text: str) -> bool:
    """Whether YAML ``text`` holds no document (empty, blank or only comments)."""
    return yaml.compose(text, Loader=yaml.SafeLoader) is None


def optional_item(schema):
    """``T`` for a schema ``Optional[T]`` (a field that may be null), else None."""
    if typing.get_origin(schema) is typing.Union:
        items = [item for item in typing.get_args(schema) if item is not type(None)]
        if len(items) == 1 and len(typing.get_args(schema)) == 2:
            return items[0]
    return None


def _type_name(schema) -> str:
    if optional_item(schema) is not None:
        return f"{_type_name(optional_item(schema))} or null"
    origin = typing.get_origin(schema)
    if origin in (list, List):
        (item,) = typing.get_args(schema)
        plural = {float: "numbers", int: "integers", bool: "booleans", str: "strings"}
        if item in plural:
            return f"a list of {plural[item]}"
        return f"a list (of {_type_name(item)})"
    if schema is float:
        return "a number"
    if schema is int:
        return "an integer"
    if schema is bool:
        return "true or false"
    if schema is str:
        return "a string"
    return f"a mapping ({schema.__name__})"


def schema_fields(schema) -> Dict[str, object]:
    """{field name: type} of a dataclass or of a Drake config binding (``__fields__``)."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {field.name: hints[field.name] for field in dataclasses.fields(schema)}
    return {field.name: field.type for field in schema.__fields__}


def check_yaml_data(data, schema, key: str = "", what: str = "a scenario") -> None:
    """Check parsed YAML ``data`` against ``schema`` (a dataclass, Drake config or field type).

    Raises ValueError ``"key 'a.b[2].c': reason"`` for the first unknown key or value of the wrong
    type (yaml_load_typed's own errors do not always say which key); ``what`` names the top level
    in the unknown-key message. Values are range-checked afterwards by the configs' ``validate``.
    """
    where = f"key {key!r}" if key else "the top level"
    if optional_item(schema) is not None:
        if data is not None:
            check_yaml_data(data, optional_item(schema), key, what)
        return
    origin = typing.get_origin(schema)
    if origin in (list, List):
        (item_schema,) = typing.get_args(schema)
        if not isinstance(data, list):
            raise ValueError(f"{where}: expected {_type_name(schema)}, got {excerpt(data)}")
        for index, item in enumerate(data):
            check_yaml_data(item, item_schema, f"{key}[{index}]", what)
        return
    if origin in (dict, Dict):
        key_schema, value_schema = typing.get_args(schema)
        if not isinstance(data, dict):
            raise ValueError(f"{where}: expected a mapping, got {excerpt(data)}")
        for name, value in data.items():
            check_yaml_data(name, key_schema, key, what)
            check_yaml_data(value, value_schema, f"{key}.{name}", what)
        return
    if schema in (float, int, bool, str):
        if data is None:
            raise ValueError(f"{where}: has no value (expected {_type_name(schema)})")
        if schema is float:
            good = (isinstance(data, (int, float)) and not isinstance(data, bool)) or (
                is_number_text(data))
        elif schema is int:
            good = isinstance(data, int) and not isinstance(data, bool)
        elif schema is bool:
            good = isinstance(data, bool)
        else:
            good = isinstance(data, str)
        if not good:
            raise ValueError(f"{where}: expected {_type_name(schema)}, got {excerpt(data)}")
        return
    # A nested config.
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected {_type_name(schema)}, got {excerpt(data)}")
    fields = schema_fields(schema)
    for name, value in data.items():
        child = f"{key}.{name}" if key else str(name)
        if name not in fields:
            raise ValueError(f"key {child!r}: unknown key (the keys of "
                             f"{key or what} are {', '.join(fields)})")
        check_yaml_data(value, fields[name], child, what)

"""Config dataclasses from YAML files and command lines, with errors that name the bad value.

Defaults of a dataclass < ``--config file.yaml`` < ``--<field> value``. Used by the
trainers, the evaluation CLI and the models that store their config in checkpoints.

A field whose type is itself a config dataclass (a trainer's ``model``) is nested: a YAML
mapping (``model: {d_model: 128}``) and ``--model.d-model 128`` on the command line.

A renamed field keeps its old name readable: the dataclass lists it in a ``RENAMED`` class
variable (old name -> new name), and YAML files, configs recorded in checkpoints and run folders
with the old name still load (a YAML file or a dict given to :func:`make_config` warns with a
``DeprecationWarning``). On the command line the old flag is an error naming the new one.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import reprlib
import sys
import typing
import warnings
from pathlib import Path
from typing import Any, Sequence, TypeVar

import yaml

C = TypeVar("C")


def _field_type(cls, field: dataclasses.Field):
    hints = typing.get_type_hints(cls)
    return hints.get(field.name, str)


def _coerce(value: Any, kind, name: str):
    """Casts a YAML/CLI value to a dataclass field's type, naming the field on failure."""
    origin = typing.get_origin(kind)
    args = [a for a in typing.get_args(kind) if a is not type(None)]
    if value is None:
        return None
    if origin is typing.Union and args:
        kind, origin = args[0], typing.get_origin(args[0])
    try:
        if kind is bool:
            if isinstance(value, str):
                if value.lower() in ("1", "true", "yes", "on"):
                    return True
                if value.lower() in ("0", "false", "no", "off"):
                    return False
                raise ValueError(value)
            if isinstance(value, (bool, int)) and value in (0, 1):
                return bool(value)
            raise ValueError(value)
        if origin in (list, tuple):
            if isinstance(value, str):
                value = [v for v in value.split(",") if v]
            if not isinstance(value, (list, tuple)):
                raise ValueError(value)
            inner = typing.get_args(kind)[0] if typing.get_args(kind) else str
            items = [_coerce(v, inner, name) for v in value]
            return tuple(items) if origin is tuple else items
        if kind in (int, float, str):
            if isinstance(value, (list, tuple, dict)):  # str([1, 2]) would pass as a string
                raise ValueError(value)
            if kind is int and isinstance(value, float) and not value.is_integer():
                raise ValueError(value)
            if kind in (int, float) and isinstance(value, bool):
                raise ValueError(value)
            return kind(value)
    except (TypeError, ValueError):
        raise ValueError(f"Config field {name!r} expects {getattr(kind, '__name__', kind)}, "
                         f"got {reprlib.repr(value)}.") from None
    return value


def load_yaml(path: str | os.PathLike) -> dict:
    """Reads a YAML mapping with errors that name the file.

    Raises:
        FileNotFoundError: no such file.
        ValueError: malformed YAML or not a mapping.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"Config file {path} does not exist.")
    try:
        text = path.read_text()
        # Aliases (*name) can expand a few lines into billions of entries ("billion laughs").
        if any(isinstance(event, yaml.AliasEvent) for event in yaml.parse(text, Loader=yaml.SafeLoader)):
            raise ValueError(f"Config file {path} uses YAML aliases (*name); write the values out instead.")
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f"Config file {path} is not valid YAML: {err}") from err
    except UnicodeDecodeError as err:
        raise ValueError(f"Config file {path} is not UTF-8 text: {err}") from err
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ValueError(f"Config file {path} must hold a mapping of field: value, got {type(data).__name__}.")
    return data


def _nested(kind) -> bool:
    return isinstance(kind, type) and dataclasses.is_dataclass(kind)


def _make_nested(kind, value, field: dataclasses.Field):
    """A nested config: the given entries override the field's default (not ``kind``'s own defaults)."""
    name = field.name
    if isinstance(value, kind):
        return value
    if not isinstance(value, dict):
        raise ValueError(f"Config field {name!r} expects a mapping of {kind.__name__} fields, got {reprlib.repr(value)}.")
    if field.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        unknown = sorted(set(value) - {f.name for f in dataclasses.fields(kind)})
        value = value if unknown else {**dataclasses.asdict(field.default_factory()), **value}  # type: ignore[misc]
    try:
        return make_config(kind, value)
    except ValueError as err:
        raise ValueError(f"Config field {name!r}: {err}") from None


def renamed_fields(cls) -> dict[str, str]:
    """Old field name -> current name of config dataclass ``cls`` (its ``RENAMED`` class variable)."""
    return dict(getattr(cls, "RENAMED", None) or {})


def _outside_this_module() -> int:
    """The ``stacklevel`` of the first caller outside this module (whose code holds the old name)."""
    frame, level = sys._getframe(1), 1
    while frame is not None and frame.f_globals.get("__name__") == __name__:
        frame, level = frame.f_back, level + 1
    return level


def upgrade_names(cls, values: dict, source: str = "", warn: bool = True) -> dict:
    """``values`` with the old names of renamed fields (``cls.RENAMED``) replaced by the current ones.

    Nested configs are upgraded with their own class's ``RENAMED``.

    Args:
        cls: the config dataclass.
        values: field name -> value, e.g. a YAML file or a config recorded in a checkpoint.
        source: where ``values`` come from, for the messages (e.g. the file's path).
        warn: issue a ``DeprecationWarning`` naming each old and new name (off for records a
            user does not edit, such as a checkpoint's).

    Raises:
        ValueError: a field given under both its old and its new name.
    """
    renamed = renamed_fields(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    where = f" in {source}" if source else ""
    out = {}
    for key, value in values.items():
        name = renamed.get(key, key)
        if name != key:
            if name in values:
                raise ValueError(f"{cls.__name__} field {key!r} was renamed {name!r}, and both are given{where}: "
                                 f"keep only {name!r}.")
            if warn:
                warnings.warn(f"{cls.__name__} field {key!r} was renamed {name!r}{where}; use {name!r}.",
                              DeprecationWarning, stacklevel=_outside_this_module())
        field = fields.get(name)
        if field is not None and isinstance(value, dict) and _nested(_field_type(cls, field)):
            value = upgrade_names(_field_type(cls, field), value, source, warn)
        out[name] = value
    return out


def make_config(cls: type[C], values: dict) -> C:
    """Builds config dataclass ``cls`` from a dict, rejecting unknown keys and bad types.

    Old names of renamed fields (``cls.RENAMED``) are accepted with a ``DeprecationWarning``.
    """
    if isinstance(values, dict):
        values = upgrade_names(cls, values)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ValueError(f"Unknown config key(s) {unknown} for {cls.__name__}; valid keys: {sorted(fields)}.")
    kwargs = {}
    for k, v in values.items():
        kind = _field_type(cls, fields[k])
        kwargs[k] = _make_nested(kind, v, fields[k]) if _nested(kind) else _coerce(v, kind, k)
    cfg = cls(**kwargs)
    validate = getattr(cfg, "validate", None)
    if callable(validate):
        validate()
    return cfg


def parse_config(cls: type[C], argv: Sequence[str] | None = None, description: str | None = None) -> C:
    """Defaults of ``cls``, overridden by ``--config file.yaml``, overridden by ``--<field> value``.

    ``--help`` lists every field with its default and the first line of its doc comment. The flag
    of a renamed field's old name (``cls.RENAMED``) is an error naming the new flag.
    """
    parser = argparse.ArgumentParser(description=description or (cls.__doc__ or "").strip().splitlines()[0])
    parser.add_argument("--config", help="YAML file of field: value overrides")
    flag = lambda name, outer="": f"--{outer}{'.' if outer else ''}{name.replace('_', '-')}"  # noqa: E731
    old_flags = {f"renamed:{flag(old)}": (flag(old), flag(new)) for old, new in renamed_fields(cls).items()}
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore
        kind = _field_type(cls, f)
        if _nested(kind):  # --model.d-model 128
            for inner in dataclasses.fields(kind):
                parser.add_argument(flag(inner.name, f.name), dest=f"{f.name}.{inner.name}",
                                    default=None, help=f"{kind.__name__}.{inner.name} "
                                                       f"(default: {getattr(default, inner.name)!r})")
            old_flags.update({f"renamed:{flag(old, f.name)}": (flag(old, f.name), flag(new, f.name))
                              for old, new in renamed_fields(kind).items()})
            continue
        parser.add_argument(flag(f.name), dest=f.name, default=None,
                            help=f"{f.metadata.get('help', '')} (default: {default!r})")
    for dest, (old, _) in old_flags.items():
        parser.add_argument(old, dest=dest, default=None, help=argparse.SUPPRESS)
    args = vars(parser.parse_args(argv))
    for dest, (old, new) in old_flags.items():
        if args.pop(dest) is not None:
            parser.error(f"{old} was renamed {new}.")
    path = args.pop("config")
    values = upgrade_names(cls, load_yaml(path), source=str(path)) if path else {}
    for key, value in args.items():
        if value is None:
            continue
        outer, dot, inner = key.partition(".")
        if dot:
            nested = values.get(outer, {})
            if not isinstance(nested, dict):
                raise ValueError(f"Config field {outer!r} expects a mapping, got {reprlib.repr(nested)}.")
            values[outer] = {**nested, inner: value}
        else:
            values[key] = value
    return make_config(cls, values)


def config_dict(cfg) -> dict:
    """A config as plain data (tuples as lists, nested configs as dicts)."""
    def plain(value):
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        return list(value) if isinstance(value, tuple) else value

    return plain(dataclasses.asdict(cfg))


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def config_changes(saved: dict, cfg, ignore=()) -> list[str]:
    """Fields of ``cfg`` whose value differs from a run's ``saved`` config dict.

    A field missing from ``saved`` counts as its default: a field added to the code since the
    run was started, left at its default, does not stop the run from resuming. (Trainer
    configs give every field a default, so ``type(cfg)()`` is their defaults.) A field renamed
    since (``RENAMED``) is compared under its new name. Nested configs are compared field by
    field, named ``outer.inner``.
    """
    before = {**_flat(config_dict(type(cfg)())), **_flat(upgrade_names(type(cfg), saved, warn=False))}
    now = _flat(config_dict(cfg))
    return sorted(k for k in now if k not in ignore and before.get(k) != now[k])

"""legged_gym-style nested configuration classes.

A task configuration is a class whose attributes are plain values or nested classes
(``class rewards: class scales: base_pos = 5.0``). A new jump subclasses it and changes a few fields.
Instantiating a config instantiates every nested class recursively, so that one run can change fields
without touching the class itself.

Typos are the classic failure of this style: a subclass that writes ``class rewards: base_poss = 5``
silently adds a field nobody reads. :func:`validate_config` compares a config against the base class
it derives from and refuses unknown names and wrong types at start-up, before any training starts.
"""

from __future__ import annotations

import inspect
import math
from typing import Any


class BaseConfig:
    """Instantiate all nested config classes so that fields can be changed per instance."""

    def __init__(self) -> None:
        _init_member_classes(self)


def _init_member_classes(obj: Any) -> None:
    for key in dir(obj):
        if key.startswith("__"):
            continue
        var = getattr(obj, key)
        if inspect.isclass(var):
            instance = var()
            setattr(obj, key, instance)
            _init_member_classes(instance)


def config_schema(cfg: Any) -> Any:
    """A fresh instance of the root of ``cfg``'s config family (the class that derives from BaseConfig directly).

    It is the schema a config is checked against, and its values are the "nothing switched on" baseline that a
    run saved before a field existed is read with. Found from the class hierarchy, so the library needs no import
    of the task package.
    """
    cls = type(cfg)
    for klass in cls.__mro__:
        if BaseConfig in klass.__bases__:
            return klass()
    raise TypeError(f"{cls.__name__} does not derive from BaseConfig")


def _is_section(value: Any) -> bool:
    """A nested section is a (config) object that is neither a plain value nor a container."""
    return not isinstance(value, (int, float, str, bool, list, tuple, dict, type(None))) and not callable(value)


def _fields(obj: Any) -> dict[str, Any]:
    return {k: getattr(obj, k) for k in dir(obj) if not k.startswith("_") and not callable(getattr(obj, k))}


def class_to_dict(obj: Any) -> Any:
    """Turn a config instance into nested dicts (for YAML dumps and rsl-rl's dict config)."""
    if not hasattr(obj, "__dict__") and not _is_section(obj):
        return obj
    if isinstance(obj, (int, float, str, bool, type(None))):
        return obj
    if isinstance(obj, (list, tuple)):
        return [class_to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: class_to_dict(v) for k, v in obj.items()}
    return {k: class_to_dict(v) for k, v in _fields(obj).items()}


def update_from_dict(obj: Any, values: dict[str, Any], path: str = "", strict: bool = True) -> list[str]:
    """Write nested dict values into a config instance.

    A name the config does not have raises ``KeyError`` (a typo on the command line), unless ``strict`` is
    False: then it is skipped and returned, so that a run saved by an older version still loads.
    """
    skipped: list[str] = []
    for key, value in values.items():
        where = f"{path}.{key}" if path else key
        if not hasattr(obj, key):
            if strict:
                raise KeyError(f"config has no field '{where}'")
            skipped.append(where)
            continue
        current = getattr(obj, key)
        if _is_section(current) and isinstance(value, dict):
            skipped += update_from_dict(current, value, where, strict)
        else:
            if _is_int(current) and isinstance(value, float) and value.is_integer():
                value = int(value)  # 4.0 for a count is 4; 4.5 stays and is refused by validate_config
            setattr(obj, key, value)
    return skipped


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _type_ok(value: Any, reference: Any) -> bool:
    if reference is None or value is None:
        return True
    if isinstance(reference, bool):
        return isinstance(value, bool)
    if _is_int(reference):
        return _is_int(value)
    if isinstance(reference, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if isinstance(reference, (list, tuple)):
        return isinstance(value, (list, tuple))
    return isinstance(value, type(reference))


def validate_config(cfg: Any, schema: Any, path: str = "", open_sections: tuple[str, ...] | None = None) -> None:
    """Check that ``cfg`` only uses field names that ``schema`` (the base config) defines, with matching types.

    ``open_sections`` lists dotted paths whose keys are free-form (e.g. ``rewards.scales``, where a new
    reward term is a new key), those are only checked for numeric values. By default they are the schema's
    ``_open_sections`` class attribute.

    Raises:
        ValueError: naming every offending field, so a typo fails at start-up, not mid-training.
    """
    if open_sections is None:
        open_sections = tuple(getattr(schema, "_open_sections", ()))
    errors: list[str] = []
    _collect_errors(cfg, schema, path, open_sections, errors)
    if errors:
        raise ValueError("invalid config:\n  " + "\n  ".join(errors))


def _collect_errors(cfg: Any, schema: Any, path: str, open_sections: tuple[str, ...], errors: list[str]) -> None:
    cfg_fields, schema_fields = _fields(cfg), _fields(schema)
    for key, value in cfg_fields.items():
        where = f"{path}.{key}" if path else key
        if _has_non_finite(value):
            errors.append(f"'{where}' is {value!r}: numbers must be finite")
            continue
        if path in open_sections:
            if not _is_section(value) and not isinstance(value, (int, float)):
                errors.append(f"'{where}' must be a number, got {type(value).__name__}")
            continue
        if key not in schema_fields:
            known = ", ".join(sorted(schema_fields))
            errors.append(f"unknown field '{where}' (known here: {known})")
            continue
        reference = schema_fields[key]
        if _is_section(reference):
            if not _is_section(value):
                errors.append(f"'{where}' must be a section, got {type(value).__name__}")
            else:
                _collect_errors(value, reference, where, open_sections, errors)
        elif not _type_ok(value, reference):
            expected = "an integer" if _is_int(reference) else type(reference).__name__
            errors.append(f"'{where}' is {value!r} ({type(value).__name__}), expected {expected}")


def _has_non_finite(value: Any) -> bool:
    if isinstance(value, float):
        return not math.isfinite(value)
    if isinstance(value, (list, tuple)):
        return any(_has_non_finite(v) for v in value)
    return False

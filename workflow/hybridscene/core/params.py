"""Parameter dataclasses: each setting's default, description and bounds, declared once.

Every parameter class of the pipeline (a stage's config section, a section of a scene description) declares
its fields with :func:`param`::

    @dataclass
    class FilterParams:
        min_consistent: int = param(2, "keep pixels consistent with at least this many neighbours", minimum=1)

The default is the dataclass default; ``metadata["help"]`` is the description that the stage's ``--help``
shows and that :mod:`hybridscene.core.config_schema` writes into ``config/schema.yaml``, with the optional
bounds (``minimum``, ``maximum``, ``exclusive_minimum``) and ``choices``. :func:`from_mapping` builds such a
class from a YAML mapping with errors that name the offending key.
"""

from __future__ import annotations

import copy
import dataclasses
import types
import typing
from dataclasses import dataclass, field

from .errors import PipelineError

BOUNDS = ("minimum", "maximum", "exclusive_minimum", "exclusive_maximum")


def param(default, help: str, *, minimum=None, maximum=None, exclusive_minimum=None, exclusive_maximum=None,
          choices: typing.Sequence | None = None, items: dict | None = None):
    """A dataclass field with ``default`` (lists and dicts are copied per instance), its one-line
    description ``help`` and optional bounds / allowed values (checked by :func:`check` and the schema);
    ``items``: bounds of each element of a list / tuple, e.g. ``{"exclusive_minimum": 0}``."""
    metadata: dict = {"help": help}
    for key, value in zip(BOUNDS, (minimum, maximum, exclusive_minimum, exclusive_maximum)):
        if value is not None:
            metadata[key] = value
    if choices is not None:
        metadata["choices"] = tuple(choices)
    if items:
        unknown = set(items) - set(BOUNDS)
        if unknown:
            raise ValueError(f"param items: unknown bound(s) {sorted(unknown)}; known: {BOUNDS}")
        metadata["items"] = dict(items)
    if isinstance(default, (list, dict, set)):
        return field(default_factory=lambda d=default: copy.deepcopy(d), metadata=metadata)
    return field(default=default, metadata=metadata)


@dataclass
class NoParams:
    """Parameters of a stage that has none."""


def default_of(f: dataclasses.Field):
    """The default value of a dataclass field (``default_factory`` called)."""
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    raise ValueError(f"field {f.name} has no default")


def is_union(tp) -> bool:
    """Whether the annotation ``tp`` is ``Optional[X]``, ``Union[...]`` or ``X | Y``."""
    return typing.get_origin(tp) is typing.Union or isinstance(tp, types.UnionType)


def _coerce(value, tp, where: str):
    """``value`` as type ``tp`` (int -> float, list -> tuple), or a PipelineError naming ``where``."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if is_union(tp):
        for option in args:
            try:
                return _coerce(value, option, where)
            except PipelineError:
                pass
        names = " or ".join("null" if a is type(None) else getattr(a, "__name__", str(a)) for a in args)
        raise PipelineError(f"{where} must be {names}, got {value!r}")
    if tp is type(None):
        if value is None:
            return None
    elif tp is typing.Any:
        return value
    elif tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif tp is str:
        if isinstance(value, str):
            return value
    elif origin in (tuple, list):
        if isinstance(value, (list, tuple)):
            if origin is tuple and args and args[-1] is not Ellipsis:
                if len(value) != len(args):
                    raise PipelineError(f"{where} must have {len(args)} elements, got {value!r}")
                items = [_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args))]
            else:
                inner = args[0] if args else typing.Any
                items = [_coerce(v, inner, f"{where}[{i}]") for i, v in enumerate(value)]
            return tuple(items) if origin is tuple else items
    elif origin is dict or tp is dict:
        if isinstance(value, dict):
            return value
    else:
        return value
    raise PipelineError(f"{where} must be {getattr(tp, '__name__', str(tp))}, got {value!r}")


_RELATIONS = {"minimum": (">=", lambda v, b: v >= b), "maximum": ("<=", lambda v, b: v <= b),
              "exclusive_minimum": (">", lambda v, b: v > b), "exclusive_maximum": ("<", lambda v, b: v < b)}


def _check_bounds(value, bounds: dict, where: str) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return
    for key, bound in bounds.items():
        relation, ok = _RELATIONS[key]
        if not ok(value, bound):
            raise PipelineError(f"{where} must be {relation} {bound}, got {value!r}")


def check(obj, where: str = "") -> None:
    """Check the bounds and choices that the fields of the dataclass instance ``obj`` declare."""
    prefix = f"{where}." if where else ""
    for f in dataclasses.fields(obj):
        value, md = getattr(obj, f.name), f.metadata
        if "choices" in md and value not in md["choices"]:
            raise PipelineError(f"{prefix}{f.name} must be one of {list(md['choices'])}, got {value!r}")
        _check_bounds(value, {k: md[k] for k in BOUNDS if k in md}, f"{prefix}{f.name}")
        if "items" in md and isinstance(value, (list, tuple)):
            for i, v in enumerate(value):
                _check_bounds(v, md["items"], f"{prefix}{f.name}[{i}]")


def from_mapping(cls, values: dict | None, where: str):
    """Build the dataclass ``cls`` from a mapping (a YAML section named ``where``, e.g. "camera_rig").

    Unknown keys, values of the wrong type and values outside the declared bounds are a
    :class:`PipelineError` naming the key (``camera_rig.n_views``); missing keys take the defaults.
    """
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise PipelineError(f"{where} must be a mapping, got {values!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise PipelineError(f"unknown parameter(s) {', '.join(f'{where}.{k}' for k in unknown)}; "
                            f"known: {', '.join(sorted(fields))}")
    hints = typing.get_type_hints(cls)
    obj = cls(**{k: _coerce(v, hints[k], f"{where}.{k}") for k, v in values.items()})
    check(obj, where)
    return obj

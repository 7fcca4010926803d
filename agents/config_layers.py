"""Configuration files as a base plus overlays.

A file may name a parent with ``"extends": "PARENT.json"`` (a path relative to the file's own
folder); the rest of the file is then an RFC 7386 JSON merge patch over the parent, resolved
first (chains allowed, cycles refused):

- an object in the patch merges into the parent's object, key by key;
- ``null`` deletes the key;
- anything else, arrays included, replaces the parent's value whole.

A patch may not change a field's JSON type (an object into a number, a list into a string, ...):
such a patch is almost always a typo, so it is refused rather than silently replacing a whole
section. Deleting with ``null``, adding a new key and setting a field the parent leaves ``null``
are not type changes. Every error is one line naming the file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

EXTENDS = "extends"


class _TypeChange(Exception):
    """Internal: where (dotted field) a patch changes a type, and from what to what."""

    def __init__(self, field: str, old: str, new: str) -> None:
        super().__init__(field, old, new)
        self.field, self.old, self.new = field, old, new


def json_type(value: Any) -> str:
    """The JSON type of a parsed value: null, boolean, number, string, array or object (int and
    float are both numbers, as JSON has one number type)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        return "array"
    if isinstance(value, dict):
        return "object"
    raise TypeError(f"not a JSON value: {value!r}")


def merge_patch(target: Any, patch: Any, *, keep_types: bool = False) -> Any:
    """RFC 7386 MergePatch(target, patch) as a new value (neither argument is modified). With
    ``keep_types``, a patch that replaces a non-null value by one of another JSON type raises
    ValueError naming the field."""
    try:
        return _merge(target, patch, keep_types, "")
    except _TypeChange as e:
        raise ValueError(f"the patch changes {e.field} from {e.old} to {e.new}") from None


def _merge(target: Any, patch: Any, keep_types: bool, where: str) -> Any:
    if not isinstance(patch, dict):
        return _copy(patch)
    result = _copy(target) if isinstance(target, dict) else {}
    for key, value in patch.items():
        field = f"{where}.{key}" if where else key
        if value is None:
            result.pop(key, None)
            continue
        old = result.get(key)
        if keep_types and old is not None and json_type(old) != json_type(value):
            raise _TypeChange(field, json_type(old), json_type(value))
        result[key] = _merge(old, value, keep_types, field)
    return result


def _copy(value: Any) -> Any:
    # parsed JSON holds only dicts, lists and scalars: a structural copy suffices
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value


def _read_object(p: Path, extended_by: Path | None) -> dict[str, Any]:
    by = "" if extended_by is None else f" (extended by {str(extended_by)!r})"
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"configuration file {str(p)!r} does not exist{by}") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"configuration file {str(p)!r} is not valid JSON: {e}{by}") from None
    if not isinstance(data, dict):
        raise ValueError(f"configuration file {str(p)!r} must hold a JSON object{by}")
    return data


def load_layered(path: str | Path) -> dict[str, Any]:
    """The configuration in ``path`` with its ``extends`` chain resolved: the root file's object,
    then each overlay's merge patch down to ``path`` (the ``extends`` keys removed)."""
    chain: list[tuple[Path, dict[str, Any]]] = []  # path first, its root last
    p, child = Path(path), None
    while True:
        if any(p.resolve() == q.resolve() for q, _ in chain):
            names = " -> ".join(q.name for q in [*(q for q, _ in chain), p])
            raise ValueError(f"configuration file {str(chain[0][0])!r}: its {EXTENDS} chain has a cycle "
                             f"({names})")
        data = _read_object(p, child)
        chain.append((p, data))
        parent = data.pop(EXTENDS, None)
        if parent is None:
            break
        if not isinstance(parent, str) or not parent:
            raise ValueError(f"configuration file {str(p)!r}: {EXTENDS} = {parent!r}; allowed a file name "
                             "(a non-empty string, relative to the file's folder)")
        p, child = p.parent / parent, p
    resolved = chain[-1][1]
    for (p, patch), (parent_path, _) in zip(reversed(chain[:-1]), reversed(chain[1:])):
        try:
            resolved = merge_patch(resolved, patch, keep_types=True)
        except ValueError as e:
            raise ValueError(f"configuration file {str(p)!r}: {e} (over {str(parent_path)!r})") from None
    return resolved

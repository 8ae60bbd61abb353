"""A small TOML writer for configs (the standard library reads TOML but does not write it).

Tables are dicts; nested dicts become sub-tables ``[a.b]``; ``None`` values are left out.
Only the value types a config holds are written: booleans, numbers, strings and lists.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(i) for i in v) + "]"
    return repr(v)


def dumps(tables: Mapping[str, Mapping[str, Any]]) -> str:
    """TOML text of ``{table: {key: value or sub-table}}``."""
    lines: list[str] = []

    def table(name: str, values: Mapping[str, Any]) -> None:
        lines.append(f"[{name}]")
        lines.extend(
            f"{k} = {_value(v)}"
            for k, v in values.items()
            if not isinstance(v, Mapping) and v is not None
        )
        lines.append("")
        for k, v in values.items():
            if isinstance(v, Mapping):
                table(f"{name}.{k}", v)

    for name, values in tables.items():
        table(name, values)
    return "\n".join(lines)

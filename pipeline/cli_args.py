"""Argument parsing shared by the commands and tools (`segment`, `planes`, the benchmarks)."""

from __future__ import annotations

import ast
import dataclasses
from typing import TypeVar

from recordings.frame import Intrinsics

Config = TypeVar("Config")


def with_overrides(base: Config, pairs: list[str]) -> Config:
    """A frozen config with fields replaced from 'FIELD=VALUE' strings (VALUE a Python literal, else
    the text itself): `--set mode_fraction=0.6`."""
    changes: dict[str, object] = {}
    for pair in pairs:
        name, _, text = pair.partition("=")
        try:
            changes[name] = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            changes[name] = text
    return dataclasses.replace(base, **changes) if changes else base  # type: ignore[type-var]


def parse_intrinsics(text: str | None, width: int, height: int) -> Intrinsics:
    """'fx,fy,cx,cy' (or None: Kinect v2 nominal, scaled to the image's size) -> Intrinsics."""
    if text is None:
        nominal = Intrinsics.kinect2_depth()
        if (width, height) == (nominal.width, nominal.height):
            return nominal
        sx, sy = width / nominal.width, height / nominal.height
        return Intrinsics(width, height, nominal.fx * sx, nominal.fy * sy,
                          (nominal.cx + 0.5) * sx - 0.5, (nominal.cy + 0.5) * sy - 0.5)
    try:
        fx, fy, cx, cy = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--intrinsics must be fx,fy,cx,cy (four numbers), got {text!r}") from None
    return Intrinsics(width, height, fx, fy, cx, cy)

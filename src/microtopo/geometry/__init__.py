"""Geometry: support planes and frames."""

from ._plane import fit_plane, resolve_up

__all__ = ["fit_plane", "resolve_up"]

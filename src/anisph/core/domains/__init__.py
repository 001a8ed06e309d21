"""Domains: where a cloud lives, given by a signed distance (:class:`Domain`; theory §15.1).

:mod:`~anisph.core.domains.base`
    the :class:`Domain` contract and the :class:`Facets` of a faceted boundary
:mod:`~anisph.core.domains.box`
    :class:`Box`, an axis-aligned box (2D, 3D)
:mod:`~anisph.core.domains.polygon`
    :class:`Polygon`, a simple polygon (2D)
:mod:`~anisph.core.domains.implicit`
    :class:`Implicit`, the domain of a signed distance function; :func:`disc`, :func:`ball`
:mod:`~anisph.core.domains.surface`
    :class:`Surface`, the inside of a closed triangulated surface (3D)
:mod:`~anisph.core.domains.tangents`
    :class:`Tangents`, the domain of a cloud's boundary points and their normals
"""

from .base import Domain, Facets, Spacing
from .box import Box
from .implicit import Implicit, ball, disc
from .polygon import Polygon
from .surface import Surface
from .tangents import Tangents

__all__ = [
    "Box",
    "Domain",
    "Facets",
    "Implicit",
    "Polygon",
    "Spacing",
    "Surface",
    "Tangents",
    "ball",
    "disc",
]

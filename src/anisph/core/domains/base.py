"""What every domain answers (:class:`Domain`), and the planar pieces of a faceted boundary
(:class:`Facets`) that the cell schemes clip their cells by.

A domain is a closed set Omega in R^d (d = 2, 3) given by its signed distance
phi(x) = +/- dist(x, dOmega), negative inside. Everything else is derived from it: x is in Omega
where phi(x) <= 0, the closest boundary point of x is x - phi(x) n(x) and n(x) = grad phi there is
the outward unit normal.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

BOX_MEASURE = 1e-12
"""Relative tolerance of :attr:`Domain.is_box`."""

Spacing = float | Callable[[NDArray[np.float64]], NDArray[np.float64]]
"""A particle spacing: a positive number, or a callable (Q, d) points -> (Q,) positive spacings
(a graded cloud)."""


@dataclass(frozen=True, eq=False)
class Facets:
    """The planar pieces of a faceted boundary: its (d-1)-simplices (segments in 2D, triangles in
    3D), each on one of P planes n_k . x = c_k with n_k the outward unit normal.

    Attributes
    ----------
    simplices : (T, d, d) the vertices of each simplex
    plane : (T,) the plane of each simplex
    normal : (P, d) the planes' outward unit normals
    offset : (P,) c_k
    """

    simplices: NDArray[np.float64]
    plane: NDArray[np.int64]
    normal: NDArray[np.float64]
    offset: NDArray[np.float64]

    @property
    def count(self) -> int:
        """P, the number of planes."""
        return len(self.offset)


class Domain(ABC):
    """A closed domain of R^2 or R^3 (module docstring).

    Subclasses give :meth:`distance`, :meth:`closest`, :meth:`sample_boundary`, :attr:`measure`,
    :meth:`scaled` and the bounding box; :attr:`facets` is None for a curved boundary.
    """

    dim: int
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    @abstractmethod
    def distance(self, points: ArrayLike) -> NDArray[np.float64]:
        """phi at ``points`` (Q, d): the signed distance to the boundary, negative inside, (Q,)."""

    @abstractmethod
    def closest(self, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The closest boundary point of each of ``points`` (Q, d), and the outward unit normal
        there ((Q, d) each; at a corner of a faceted boundary, the normalised sum of its facets'
        normals)."""

    @abstractmethod
    def sample_boundary(self, spacing: Spacing) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Points on the boundary about ``spacing`` apart (corners and edges of a faceted
        boundary included) and their outward unit normals, (B, d) each."""

    @property
    @abstractmethod
    def measure(self) -> float:
        """|Omega|: the area (2D) or volume (3D)."""

    @property
    def facets(self) -> Facets | None:
        """The planar pieces of the boundary, or None where it is curved."""
        return None

    @abstractmethod
    def scaled(self, factors: ArrayLike) -> Domain:
        """The image of the domain under x -> diag(``factors``) x (the reference frame of a
        cloud with a scale)."""

    def contains(self, points: ArrayLike, tol: float = 0.0) -> NDArray[np.bool_]:
        """phi(x) <= ``tol`` at ``points`` (Q, d): the closed domain, widened by ``tol``."""
        return self.distance(points) <= tol

    def normal(self, points: ArrayLike) -> NDArray[np.float64]:
        """The outward unit normal at the closest boundary point of each of ``points``, (Q, d)."""
        return self.closest(points)[1]

    @property
    def is_box(self) -> bool:
        """Whether the domain is its bounding box: faceted, with |Omega| the box's volume to
        :data:`~anisph.core.domains.base.BOX_MEASURE` (a rectangle given as a polygon is one
        too)."""
        if self.facets is None:
            return False
        box = float(np.prod(self.upper - self.lower))
        return abs(self.measure - box) <= BOX_MEASURE * box

    @property
    def extent(self) -> float:
        """The largest side of the bounding box (the length that tolerances are relative to)."""
        return float(np.max(self.upper - self.lower))

    def _points(self, points: ArrayLike, name: str = "points") -> NDArray[np.float64]:
        """``points`` as a float (Q, d) array; ValueError naming ``name`` otherwise."""
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != self.dim:
            raise ValueError(f"{name} must be an (Q, {self.dim}) array, got shape {pts.shape}")
        return pts

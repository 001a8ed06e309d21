"""The public API's spellings (../shared/docs/API.md): the module names anisph.sph,
anisph.kernels and anisph.monotonicity are importable and are their homes."""

from __future__ import annotations

import importlib

import pytest

import anisph


@pytest.mark.parametrize(
    "old, new",
    [
        ("anisph.sph", "anisph.core.sph"),
        ("anisph.kernels", "anisph.core.kernels"),
        ("anisph.monotonicity", "anisph.analysis.monotonicity"),
    ],
)
def test_public_module_names_are_their_homes(old, new):
    assert importlib.import_module(old) is importlib.import_module(new)
    assert getattr(anisph, old.split(".")[1]) is importlib.import_module(new)


def test_api_spellings():
    from anisph.kernels import CubicSpline
    from anisph.monotonicity import certificate
    from anisph.sph import Geometry, gradient_matrix

    assert anisph.sph.gradient_matrix is gradient_matrix and anisph.Geometry is Geometry
    assert (
        anisph.kernels.CubicSpline is CubicSpline and anisph.monotonicity.certificate is certificate
    )
    assert callable(anisph.solve) and anisph.solve.__module__ == "anisph.system.driver"
    assert anisph.io.write is anisph.write


def test_the_first_releases_flat_modules_are_gone():
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("anisph.cloud")
    assert not hasattr(anisph, "study")

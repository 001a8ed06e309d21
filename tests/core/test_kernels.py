"""Kernels: normalisation, second moment, C^1 continuity, derivative consistency, error paths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from anisph.core.kernels import SUPPORT, CubicSpline, Kernel, WendlandC2, get_kernel

KERNEL_TYPES = [CubicSpline, WendlandC2]
DIMS = [1, 2, 3]
H_VALUES = [0.37, 1.0, 2.5]


def sphere_measure(dim: int, r: float) -> float:
    """|S^{d-1}| r^{d-1}: 2 (two points) in 1D, 2 pi r in 2D, 4 pi r^2 in 3D."""
    return {1: 2.0, 2: 2.0 * math.pi * r, 3: 4.0 * math.pi * r * r}[dim]


def radial_integral(func, h: float) -> float:
    """int_0^{2h} func(r) dr, split at the knot r = h where the kernels change formula."""
    total = 0.0
    for lo, hi in ((0.0, h), (h, SUPPORT * h)):
        val, _ = integrate.quad(func, lo, hi, epsabs=1e-14, epsrel=1e-13, limit=200)
        total += val
    return total


@pytest.fixture(
    params=[(k, d) for k in KERNEL_TYPES for d in DIMS], ids=lambda p: f"{p[0].__name__}-{p[1]}d"
)
def kernel(request) -> Kernel:
    ktype, dim = request.param
    return ktype(dim)


@pytest.mark.parametrize("h", H_VALUES)
def test_integral_is_one(kernel: Kernel, h: float) -> None:
    total = radial_integral(lambda r: float(kernel.value(r, h)) * sphere_measure(kernel.dim, r), h)
    assert abs(total - 1.0) < 1e-10


@pytest.mark.parametrize("h", H_VALUES)
def test_second_moment_is_identity(kernel: Kernel, h: float) -> None:
    # int (r' - r) (x) grad_{r'} W dV = -I  <=>  (1/d) int r (-W'(r)) |S^{d-1}| r^{d-1} dr = 1.
    d = kernel.dim
    total = radial_integral(lambda r: r * -float(kernel.dwdr(r, h)) * sphere_measure(d, r), h) / d
    assert abs(total - 1.0) < 1e-10


@pytest.mark.parametrize("ktype", KERNEL_TYPES)
def test_second_moment_tensor_2d_by_polar_quadrature(ktype: type[Kernel]) -> None:
    # The full tensor, not only its trace: the off-diagonal part must vanish and the diagonal be -1.
    kernel = ktype(2)
    h = 0.8

    def component(a: int, b: int) -> float:
        def integrand(theta: float, r: float) -> float:
            e = (math.cos(theta), math.sin(theta))
            # (r' - r) = r e, grad_{r'} W(|r - r'|) = W'(r) e.
            return r * e[a] * float(kernel.dwdr(r, h)) * e[b] * r

        total = 0.0
        for lo, hi in ((0.0, h), (h, 2 * h)):
            val, _ = integrate.dblquad(
                integrand, lo, hi, 0.0, 2 * math.pi, epsabs=1e-12, epsrel=1e-11
            )
            total += val
        return total

    tensor = np.array([[component(a, b) for b in range(2)] for a in range(2)])
    np.testing.assert_allclose(tensor, -np.eye(2), atol=1e-9)


@pytest.mark.parametrize("knot", [1.0, 2.0])
def test_c1_continuity_at_knots(kernel: Kernel, knot: float) -> None:
    h = 0.7
    scale_w = kernel.sigma / h**kernel.dim
    scale_dw = scale_w / h
    for eps in (1e-5, 1e-7):
        r_lo, r_hi = (knot - eps) * h, (knot + eps) * h
        jump_w = abs(float(kernel.value(r_hi, h) - kernel.value(r_lo, h)))
        jump_dw = abs(float(kernel.dwdr(r_hi, h) - kernel.dwdr(r_lo, h)))
        # A discontinuity would leave an O(1) jump; C^1 leaves O(eps) in both.
        assert jump_w < 10 * eps * scale_w
        assert jump_dw < 10 * eps * scale_dw


def test_vanishes_outside_support(kernel: Kernel) -> None:
    h = 1.3
    r = np.array([2 * h, 2 * h * (1 + 1e-12), 3 * h, 100 * h])
    assert np.all(kernel.value(r, h) == 0.0)
    assert np.all(kernel.dwdr(r, h) == 0.0)
    assert np.all(kernel.gradient_factor(r, h) == 0.0)
    assert kernel.support == SUPPORT == 2.0


def test_positive_and_decreasing_inside_support(kernel: Kernel) -> None:
    h = 0.9
    r = np.linspace(0.0, 2 * h, 401)[:-1]
    w = kernel.value(r, h)
    assert np.all(w > 0)
    assert np.all(np.diff(w) < 0)
    assert np.all(kernel.dwdr(r[1:], h) < 0)
    assert float(kernel.dwdr(0.0, h)) == 0.0


def test_dwdr_matches_finite_difference(kernel: Kernel) -> None:
    h = 0.6
    z = np.concatenate([np.linspace(0.05, 0.95, 19), np.linspace(1.05, 1.95, 19)])
    r = z * h
    step = 1e-6 * h
    fd = (kernel.value(r + step, h) - kernel.value(r - step, h)) / (2 * step)
    scale = kernel.sigma / h ** (kernel.dim + 1)
    np.testing.assert_allclose(kernel.dwdr(r, h), fd, rtol=0, atol=1e-7 * scale)


def test_gradient_factor_is_minus_dwdr_over_r(kernel: Kernel) -> None:
    h = 1.7
    r = np.linspace(1e-3, 2 * h, 500, endpoint=False)
    np.testing.assert_allclose(kernel.gradient_factor(r, h), -kernel.dwdr(r, h) / r, rtol=1e-12)
    f0 = float(kernel.gradient_factor(0.0, h))
    assert math.isfinite(f0) and f0 > 0
    # The limit r -> 0 of -W'/r is continuous (no 0/0 artefact at the origin).
    assert abs(float(kernel.gradient_factor(1e-9 * h, h)) - f0) < 1e-6 * f0


def test_scaling_with_h(kernel: Kernel) -> None:
    # W(r, h) = h^-d W(r/h, 1): the API takes the smoothing length h, not the support radius.
    z = np.linspace(0.0, 2.5, 51)
    for h in (0.3, 4.0):
        np.testing.assert_allclose(
            kernel.value(z * h, h), kernel.value(z, 1.0) / h**kernel.dim, rtol=1e-13
        )
        np.testing.assert_allclose(
            kernel.dwdr(z * h, h), kernel.dwdr(z, 1.0) / h ** (kernel.dim + 1), rtol=1e-13
        )


def test_vectorised_shapes(kernel: Kernel) -> None:
    r = np.linspace(0, 3, 12).reshape(3, 4)
    for method in (kernel.value, kernel.dwdr, kernel.gradient_factor):
        out = method(r, 1.0)
        assert out.shape == (3, 4)
        np.testing.assert_array_equal(out.ravel(), method(r.ravel(), 1.0))
        assert np.all(np.isfinite(out))


def test_cubic_1d_normalisation_constant_is_two_thirds() -> None:
    # The talk prints 3/2 (a typo); with it the 1D kernel would integrate to 2.25.
    assert CubicSpline(1).sigma == pytest.approx(2.0 / 3.0, rel=1e-15)


@pytest.mark.parametrize("ktype", KERNEL_TYPES)
def test_bad_dim(ktype: type[Kernel]) -> None:
    for dim in (0, 4, -1):
        with pytest.raises(ValueError, match="dim"):
            ktype(dim)
    for dim in (2.0, "2", True, None):
        with pytest.raises(TypeError, match="dim"):
            ktype(dim)


@pytest.mark.parametrize("h", [0.0, -1.0, math.nan, math.inf])
def test_bad_h(kernel: Kernel, h: float) -> None:
    for method in (kernel.value, kernel.dwdr, kernel.gradient_factor):
        with pytest.raises(ValueError, match="h"):
            method(np.array([0.1]), h)


def test_get_kernel() -> None:
    assert isinstance(get_kernel("cubic", 2), CubicSpline)
    assert get_kernel("wendland", 3) == WendlandC2(3)
    ker = CubicSpline(2)
    assert get_kernel(ker, 2) is ker
    with pytest.raises(ValueError, match="gauss"):
        get_kernel("gauss", 2)
    with pytest.raises(ValueError, match="dimension"):
        get_kernel(ker, 3)
    with pytest.raises(TypeError, match="kernel"):
        get_kernel(3, 2)
    with pytest.raises(ValueError, match="dim"):
        get_kernel("cubic", 4)


@pytest.mark.parametrize("name", ["cubic", "wendland"])
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_compiled_pair_kernels_evaluate_the_same_formulas(name: str, dim: int) -> None:
    # The shape functions are written once (anisph.core.kernels) and compiled for scalars.
    from anisph.core.compiled.shapes import KERNEL_CODES, _shape

    kernel = get_kernel(name, dim)
    z = np.concatenate([np.linspace(0.0, 2.5, 251), [1.0 - 1e-12, 1.0, 1.0 + 1e-12, 2.0]])
    compiled_values = np.array([_shape(float(v), KERNEL_CODES[name], dim) for v in z])
    np.testing.assert_array_equal(compiled_values[:, 0], kernel._shape(z))
    np.testing.assert_array_equal(compiled_values[:, 1], kernel._shape_dz_over_z(z))
    # ... which are the piecewise polynomials of the docstrings (f'(z)/z = 0 from z = 2 on).
    if name == "cubic":
        f = np.where(z < 1, 1 - 1.5 * z**2 + 0.75 * z**3, np.where(z < 2, 0.25 * (2 - z) ** 3, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            g = np.where(z < 1, -3 + 2.25 * z, np.where(z < 2, -0.75 * (2 - z) ** 2 / z, 0.0))
    else:
        q = np.clip(1 - z / 2, 0, None)
        f = q**3 * (1.5 * z + 1) if dim == 1 else q**4 * (2 * z + 1)
        g = -3 * q**2 if dim == 1 else -5 * q**3
    np.testing.assert_allclose(kernel._shape(z), f, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(kernel._shape_dz_over_z(z), g, rtol=1e-13, atol=1e-15)

"""Small vectors of 2 or 3 components as tuples, for the compiled pair loops.

A position, a velocity, a kernel gradient or a sum over neighbours is a tuple of ``dim``
floats: each loop is written once, for every dimension, as vector algebra
(``r_ab = sub(load(x, a, dim), load(x, b, dim))``, ``dot(r_ab, grad_w)``), and the compiler
sees a fixed number of components, kept in registers, with no allocation per pair (the role
``SVector{NDIMS}`` plays in TrixiParticles.jl). ``dim`` is a compile-time constant of the loops
(``numba.literally``): each function below has one implementation per dimension, chosen when the
loop is compiled. The operations keep the order of the hand-written components
(``u[0] * w[0] + u[1] * w[1]``), so a loop written with them gives the bits of one written
component by component.

Each function is plain Python as well (for ``NUMBA_DISABLE_JIT=1`` and for the tests); the
compiled loops use the overloads, compiled into the loop that calls them (never cached on their
own, so LLVM inlines them: no need to inline them in Numba's IR first, which only slows the
compile).
"""

from __future__ import annotations

from numba import types
from numba.core.errors import TypingError
from numba.extending import overload

from ._jit import jit  # noqa: F401  (the compiled loops' cache follows this file's source)

DIMENSIONS = (2, 3)


def load(arr, a, dim):
    """Row ``a`` of the (N, dim) array ``arr`` as a vector."""
    return tuple(arr[a, k] for k in range(dim))


def load_matrix(arr, a, dim):
    """Row ``a`` of the (N, dim^2) array ``arr`` as a dim x dim matrix (row-major tuple)."""
    return tuple(arr[a, k] for k in range(dim * dim))


def store(arr, a, u):
    """Write the vector ``u`` into row ``a`` of ``arr``."""
    for k in range(len(u)):
        arr[a, k] = u[k]


def zeros(dim):
    """The zero vector of ``dim`` components."""
    return (0.0,) * dim


def zero_matrix(dim):
    """The zero dim x dim matrix, row-major (dim^2 entries)."""
    return (0.0,) * (dim * dim)


def first(dim, c0, c1, c2):
    """The vector of the first ``dim`` of the components c0, c1, c2."""
    return (c0, c1, c2)[:dim]


def add(u, w):
    """u + w."""
    return tuple(ui + wi for ui, wi in zip(u, w))


def sub(u, w):
    """u - w."""
    return tuple(ui - wi for ui, wi in zip(u, w))


def scale(s, u):
    """s u (a scalar times a vector)."""
    return tuple(s * ui for ui in u)


def dot(u, w):
    """u . w, summed in component order."""
    total = u[0] * w[0]
    for k in range(1, len(u)):
        total = total + u[k] * w[k]
    return total


def negate(u):
    """-u."""
    return tuple(-ui for ui in u)


def divide(u, s):
    """u / s (each component divided, not multiplied by 1 / s)."""
    return tuple(ui / s for ui in u)


def outer(u, w):
    """The matrix u w^T, row-major, as one tuple of dim^2 entries (u_i w_j at i dim + j)."""
    return tuple(ui * wj for ui in u for wj in w)


def matvec(m, u):
    """M u for the row-major dim x dim matrix ``m`` (a tuple of dim^2 entries)."""
    n = len(u)
    return tuple(dot(m[i * n:(i + 1) * n], u) for i in range(n))


def _dim_of(dim) -> int:
    if isinstance(dim, types.IntegerLiteral) and dim.literal_value in DIMENSIONS:
        return dim.literal_value
    raise TypingError(f"the dimension must be a compile-time constant 2 or 3 (numba.literally), got {dim}")


def _length_of(u, lengths=DIMENSIONS) -> int:
    if isinstance(u, types.UniTuple) and u.count in lengths:
        return u.count
    raise TypingError(f"expected a tuple of {' or '.join(map(str, lengths))} floats, got {u}")



@overload(load, inline="never")
def _load(arr, a, dim):
    if _dim_of(dim) == 2:
        return lambda arr, a, dim: (arr[a, 0], arr[a, 1])
    return lambda arr, a, dim: (arr[a, 0], arr[a, 1], arr[a, 2])


@overload(load_matrix, inline="never")
def _load_matrix(arr, a, dim):
    if _dim_of(dim) == 2:
        return lambda arr, a, dim: (arr[a, 0], arr[a, 1], arr[a, 2], arr[a, 3])
    return lambda arr, a, dim: (arr[a, 0], arr[a, 1], arr[a, 2], arr[a, 3], arr[a, 4], arr[a, 5], arr[a, 6],
                                arr[a, 7], arr[a, 8])


@overload(store, inline="never")
def _store(arr, a, u):
    if _length_of(u) == 2:
        def store2(arr, a, u):
            arr[a, 0] = u[0]
            arr[a, 1] = u[1]
        return store2

    def store3(arr, a, u):
        arr[a, 0] = u[0]
        arr[a, 1] = u[1]
        arr[a, 2] = u[2]
    return store3


@overload(zeros, inline="never")
def _zeros(dim):
    if _dim_of(dim) == 2:
        return lambda dim: (0.0, 0.0)
    return lambda dim: (0.0, 0.0, 0.0)


@overload(first, inline="never")
def _first(dim, c0, c1, c2):
    if _dim_of(dim) == 2:
        return lambda dim, c0, c1, c2: (c0, c1)
    return lambda dim, c0, c1, c2: (c0, c1, c2)


@overload(zero_matrix, inline="never")
def _zero_matrix(dim):
    if _dim_of(dim) == 2:
        return lambda dim: (0.0, 0.0, 0.0, 0.0)
    return lambda dim: (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@overload(add, inline="never")
def _add(u, w):
    n = _length_of(u, (2, 3, 4, 9))  # vectors, and the 2 x 2 and 3 x 3 matrices
    if n == 2:
        return lambda u, w: (u[0] + w[0], u[1] + w[1])
    if n == 3:
        return lambda u, w: (u[0] + w[0], u[1] + w[1], u[2] + w[2])
    if n == 4:
        return lambda u, w: (u[0] + w[0], u[1] + w[1], u[2] + w[2], u[3] + w[3])
    return lambda u, w: (u[0] + w[0], u[1] + w[1], u[2] + w[2], u[3] + w[3], u[4] + w[4], u[5] + w[5],
                         u[6] + w[6], u[7] + w[7], u[8] + w[8])


@overload(sub, inline="never")
def _sub(u, w):
    if _length_of(u) == 2:
        return lambda u, w: (u[0] - w[0], u[1] - w[1])
    return lambda u, w: (u[0] - w[0], u[1] - w[1], u[2] - w[2])


@overload(scale, inline="never")
def _scale(s, u):
    if _length_of(u) == 2:
        return lambda s, u: (s * u[0], s * u[1])
    return lambda s, u: (s * u[0], s * u[1], s * u[2])


@overload(dot, inline="never")
def _dot(u, w):
    if _length_of(u) == 2:
        return lambda u, w: u[0] * w[0] + u[1] * w[1]
    return lambda u, w: u[0] * w[0] + u[1] * w[1] + u[2] * w[2]


@overload(negate, inline="never")
def _negate(u):
    if _length_of(u, (2, 3, 4, 9)) == 2:
        return lambda u: (-u[0], -u[1])
    if u.count == 3:
        return lambda u: (-u[0], -u[1], -u[2])
    if u.count == 4:
        return lambda u: (-u[0], -u[1], -u[2], -u[3])
    return lambda u: (-u[0], -u[1], -u[2], -u[3], -u[4], -u[5], -u[6], -u[7], -u[8])


@overload(divide, inline="never")
def _divide(u, s):
    if _length_of(u) == 2:
        return lambda u, s: (u[0] / s, u[1] / s)
    return lambda u, s: (u[0] / s, u[1] / s, u[2] / s)


@overload(outer, inline="never")
def _outer(u, w):
    if _length_of(u) == 2:
        return lambda u, w: (u[0] * w[0], u[0] * w[1], u[1] * w[0], u[1] * w[1])
    return lambda u, w: (u[0] * w[0], u[0] * w[1], u[0] * w[2], u[1] * w[0], u[1] * w[1], u[1] * w[2],
                         u[2] * w[0], u[2] * w[1], u[2] * w[2])


@overload(matvec, inline="never")
def _matvec(m, u):
    if _length_of(u) == 2:
        return lambda m, u: (m[0] * u[0] + m[1] * u[1], m[2] * u[0] + m[3] * u[1])
    return lambda m, u: (m[0] * u[0] + m[1] * u[1] + m[2] * u[2], m[3] * u[0] + m[4] * u[1] + m[5] * u[2],
                         m[6] * u[0] + m[7] * u[1] + m[8] * u[2])

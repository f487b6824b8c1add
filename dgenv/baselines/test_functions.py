"""The four 2-D global-optimisation test functions of dissertation section 3.4.3 (Tables 3.1-3.4).

All functions are dimensionless and vectorised over rows: ``f(X)`` takes an array whose last
axis holds (x1, x2) and returns an array of shape ``X.shape[:-1]`` (a 0-d array for one point).

Only the Goldstein-Price formula (eq. 3.9) survives in the dissertation's text; the Levy and
Freudenstein-Roth formulas and all the search domains were in figures (3.10-3.13). The formulas
and domains here are the literature's: Levy and Montalvo (1985) for Levy no. 3 and no. 5,
Freudenstein and Roth (1963) via Moré, Garbow and Hillstrom (1981), Goldstein and Price (1971),
with the domains of Jamil and Yang (2013). Each is checked against the dissertation's Tables:
evaluated at the printed PSO and GA points, they give the printed f(x1, x2) to all printed digits.

The Tables' numbers each end in a stray "2" in the text (e.g. -176.5415032, 3.0000002), an
extraction artefact: read without it (-176.541503, 3.000000) they match the functions exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

_I = np.arange(1, 6)
LEVY5_CENTRE = (-1.42513, -0.80032)
LEVY3_F_MIN = -176.54179313674564
_LEVY3_X1 = -1.3067077034283812
_LEVY3_X2 = -1.4251284279659868


def _rows(X) -> np.ndarray:
    X = np.asarray(X, dtype=float)
    if X.ndim == 0 or X.shape[-1] != 2:
        raise ValueError(f"X: the last axis must hold (x1, x2), got shape {X.shape}")
    return X


def _levy_sums(X: np.ndarray) -> np.ndarray:
    x1 = X[..., 0, None]
    x2 = X[..., 1, None]
    s1 = np.sum(_I * np.cos((_I - 1) * x1 + _I), axis=-1)
    s2 = np.sum(_I * np.cos((_I + 1) * x2 + _I), axis=-1)
    return s1 * s2


def levy3(X) -> np.ndarray:
    """Levy no. 3: sum_i i cos((i-1) x1 + i) * sum_j j cos((j+1) x2 + j), i, j = 1..5.

    On [-10, 10]^2 it has nine global minima, f = -176.541793 at x1 = -1.306708 + 2 pi k,
    x2 = -1.425128 + 2 pi l, k, l in {-1, 0, 1} (our search: 4001^2 grid, then BFGS).
    """
    return _levy_sums(_rows(X))


def levy5(X) -> np.ndarray:
    """Levy no. 5: Levy no. 3 plus (x1 + 1.42513)^2 + (x2 + 0.80032)^2.

    The quadratic term leaves one global minimum on [-10, 10]^2: f = -176.137578 at
    (-1.306853, -1.424845).
    """
    X = _rows(X)
    return _levy_sums(X) + (X[..., 0] - LEVY5_CENTRE[0]) ** 2 + (X[..., 1] - LEVY5_CENTRE[1]) ** 2


def freudenstein_roth(X) -> np.ndarray:
    """Freudenstein-Roth: (x1 - 13 + ((5 - x2) x2 - 2) x2)^2 + (x1 - 29 + ((x2 + 1) x2 - 14) x2)^2.

    Global minimum f = 0 at (5, 4). Its other local minimum, f = 48.984254 at
    (11.412779, -0.896805), lies outside [-10, 10]^2; inside, the best non-global point is on the
    edge x1 = 10: f = 49.795824 at (10, -0.979494).
    """
    X = _rows(X)
    a, b = X[..., 0], X[..., 1]
    return (a - 13.0 + ((5.0 - b) * b - 2.0) * b) ** 2 + (a - 29.0 + ((b + 1.0) * b - 14.0) * b) ** 2


def goldstein_price(X) -> np.ndarray:
    """Goldstein-Price (dissertation eq. 3.9).

    [1 + (x1 + x2 + 1)^2 (19 - 14 x1 + 3 x1^2 - 14 x2 + 6 x1 x2 + 3 x2^2)]
    * [30 + (2 x1 - 3 x2)^2 (18 - 32 x1 + 12 x1^2 + 48 x2 - 36 x1 x2 + 27 x2^2)];
    global minimum f = 3 at (0, -1).
    """
    X = _rows(X)
    a, b = X[..., 0], X[..., 1]
    p = 1.0 + (a + b + 1.0) ** 2 * (19.0 - 14.0 * a + 3.0 * a * a - 14.0 * b + 6.0 * a * b + 3.0 * b * b)
    q = 30.0 + (2.0 * a - 3.0 * b) ** 2 * (18.0 - 32.0 * a + 12.0 * a * a + 48.0 * b - 36.0 * a * b + 27.0 * b * b)
    return p * q


def _levy3_minimisers() -> tuple:
    shifts = (-2.0 * math.pi, 0.0, 2.0 * math.pi)
    return tuple((_LEVY3_X1 + s, _LEVY3_X2 + t) for s in shifts for t in shifts)


@dataclass(frozen=True)
class TestFunction:
    """A test function with its domain, its true global minimum and the dissertation's Table.

    ``bounds`` has one (min, max) row per variable; ``x_min`` lists every global minimiser in
    the domain; ``f_next`` is the lowest non-global local minimum in the domain (our search:
    2001^2 grid, then Nelder-Mead; 4 decimals), the edge of the global minimum's basin in f;
    ``printed`` holds the Table's PSO and GA results (x1, x2, f), stray "2" removed.
    """

    __test__ = False

    name: str
    table: str
    f: Callable
    bounds: tuple
    f_min: float
    x_min: tuple
    f_next: float
    printed: dict = field(default_factory=dict)


LEVY3 = TestFunction(
    "Levy no. 3", "3.1", levy3, ((-10.0, 10.0), (-10.0, 10.0)), LEVY3_F_MIN, _levy3_minimisers(), -145.4777,
    {"pso": (-1.307237, -1.424961, -176.541503), "ga": (-0.350845, -0.800321, -145.477737)})
LEVY5 = TestFunction(
    "Levy no. 5", "3.2", levy5, ((-10.0, 10.0), (-10.0, 10.0)), -176.13757800162924,
    ((-1.3068530169, -1.4248450488),), -144.5251,
    {"pso": (-1.306856, -1.424840, -176.137578), "ga": (-0.352126, -0.800322, -144.325026)})
FREUDENSTEIN_ROTH = TestFunction(
    "Freudenstein-Roth", "3.3", freudenstein_roth, ((-10.0, 10.0), (-10.0, 10.0)), 0.0, ((5.0, 4.0),), 49.7958,
    {"pso": (4.998628, 4.000058, 0.000005), "ga": (5.000000, 4.000000, 0.000000)})
GOLDSTEIN_PRICE = TestFunction(
    "Goldstein-Price", "3.4", goldstein_price, ((-2.0, 2.0), (-2.0, 2.0)), 3.0, ((0.0, -1.0),), 30.0,
    {"pso": (-0.000012, -1.000013, 3.000000), "ga": (-0.000004, -1.000000, 3.000000)})

FUNCTIONS = {"levy3": LEVY3, "levy5": LEVY5, "freudenstein_roth": FREUDENSTEIN_ROTH,
             "goldstein_price": GOLDSTEIN_PRICE}

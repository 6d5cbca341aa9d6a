"""SPHERIC Test 2 (Kleefsman et al. 2005): the water heights H1-H4 and the pressures P1-P8
measured at MARIN in the dam break against a box, and the comparisons the ``dambreak3d`` case
makes with them.

Each comparison averages both signals over the same windows of :data:`WINDOW` seconds (the
measured signal has about 1 kHz of sensor noise and impact spikes shorter than any SPH
resolution here), then:

* NRMSE: the root-mean-square difference over the windows up to ``t_max``, divided by the range
  (max - min) of the measured windows;
* the wetting time of a height gauge: the first time it reads more than :data:`WET_HEIGHT`;
* the peak of a pressure: the largest mean over a moving window of the same width, and its time.

Kleefsman K.M.T., Fekken G., Veldman A.E.P., Iwanowski B., Buchner B. (2005), J. Comput. Phys.
206(1) 363-393; Issa R., Violeau D. (2006), SPHERIC Test-case 2, Release 1.1.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ._data import read_numbers

HEIGHTS = ("H1", "H2", "H3", "H4")
PRESSURES = tuple(f"P{i}" for i in range(1, 9))
SENSORS = HEIGHTS + PRESSURES
WINDOW = 0.01
"""s: the averaging window of every comparison (the measured P1 peak is 10.2 kPa as a moving mean
over it, against 11.24 kPa for the raw 1 kHz samples)."""
WET_HEIGHT = 0.01
"""m: a gauge is wet when it reads more than 1 cm (the dry gauges read 0.1-1 mm)."""
T_COMPARE = 6.0
"""s: the simulated time of the benchmark (SPHERIC section 3.4.1), the end of every comparison."""


@lru_cache(maxsize=None)
def measured(sensor: str) -> tuple[np.ndarray, np.ndarray]:
    """(t in s, value in m or Pa) of one measured signal, ``"H1"`` ... ``"P8"``."""
    if sensor not in SENSORS:
        raise ValueError(f"unknown sensor {sensor!r}; accepted: {', '.join(SENSORS)}")
    table = read_numbers(f"spheric2_kleefsman2005_{sensor}.csv")
    unit = "m" if sensor.startswith("H") else "Pa"
    return np.asarray(table["t_s"], float), np.asarray(table[f"{sensor}_{unit}"], float)


def window_means(t: np.ndarray, y: np.ndarray, t_max: float, width: float = WINDOW) -> np.ndarray:
    """Mean of ``y`` over the windows [k w, (k + 1) w) that end by ``t_max``; NaN where a window
    holds no sample."""
    n = int(np.floor(t_max / width + 1e-9))
    k = np.floor(np.asarray(t) / width + 1e-9).astype(int)
    keep = (k >= 0) & (k < n) & np.isfinite(y)
    sums = np.bincount(k[keep], weights=np.asarray(y)[keep], minlength=n)
    counts = np.bincount(k[keep], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def nrmse(sensor: str, t: np.ndarray, y: np.ndarray, t_max: float = T_COMPARE) -> float | None:
    """The NRMSE of a simulated signal (t, y) against the measured one over 0 <= t <= t_max,
    both as window means (see the module's docstring); None where it is not defined (fewer than
    two windows hold both signals, or the measured ones do not vary)."""
    t_m, y_m = measured(sensor)
    t_max = min(t_max, float(t_m[-1]), float(np.max(t)) + 1e-12)
    sim = window_means(t, y, t_max)
    exp = window_means(t_m, y_m, t_max)
    both = np.isfinite(sim) & np.isfinite(exp)
    if np.count_nonzero(both) < 2:
        return None
    span = float(np.max(exp[both]) - np.min(exp[both]))
    if not span > 0.0:
        return None
    return float(np.sqrt(np.mean((sim[both] - exp[both]) ** 2)) / span)


def wet_time(t: np.ndarray, height: np.ndarray, threshold: float = WET_HEIGHT) -> float | None:
    """The first time a height signal reads more than ``threshold``; None if it never does."""
    wet = np.flatnonzero(np.asarray(height) > threshold)
    return float(np.asarray(t)[wet[0]]) if wet.size else None


def moving_mean(t: np.ndarray, y: np.ndarray, width: float = WINDOW) -> np.ndarray:
    """The mean of ``y`` over [t_i - w/2, t_i + w/2) at each sample time t_i (sorted t)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    sums = np.concatenate([[0.0], np.cumsum(y)])
    lo = np.searchsorted(t, t - 0.5 * width, side="left")
    hi = np.searchsorted(t, t + 0.5 * width, side="left")
    return (sums[hi] - sums[lo]) / (hi - lo)


def peak(t: np.ndarray, y: np.ndarray, t_max: float, width: float = WINDOW) -> tuple[float, float]:
    """(largest moving mean over ``width``, its time) of a signal up to ``t_max``."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    keep = t <= t_max
    means = moving_mean(t[keep], y[keep], width)
    k = int(np.argmax(means))
    return float(means[k]), float(t[keep][k])


def measured_summary(t_max: float = T_COMPARE) -> dict[str, float]:
    """The measured P1 peak (its size and time, moving means) and wetting times of H3, H2, H1."""
    out = dict(zip(("p1_peak_Pa", "p1_peak_t"), peak(*measured("P1"), t_max=min(t_max, 1.0))))
    for gauge in ("H1", "H2", "H3"):
        out[f"wet_t_{gauge}"] = wet_time(*measured(gauge))
    return out

"""Procedural albedo noise: band-limited sums of random 3D plane waves.

The synthetic scenes need texture with detail at several scales (so that stereo matching and
correlation work, seeds 000 and 003) that is a smooth, deterministic function of the 3D position
(so that every view of a surface point sees the same albedo, seed 002). No well-kept library
offers seeded, vectorised 3D solid noise with a known band limit, so it is written here (a few
lines): ``n(p) = tanh(sum_k a_k cos(2 pi w_k . p + phi_k) / (2 s))`` with wave vectors ``w_k``
of random direction and log-uniform frequency in ``[f_min, f_max]`` cycles per metre, amplitudes
``a_k ~ f^-slope``, ``s`` the standard deviation of the sum. Values lie in (-1, 1), mean 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from meshwright.core.checks import frozen


@dataclass(frozen=True, eq=False)
class WaveNoise:
    """A seeded solid noise field; call it on (n, 3) points in metres to get (n,) in (-1, 1).

    Attributes:
        waves: (k, 3) float64 wave vectors in cycles per metre.
        phases: (k,) float64 phases in radians.
        amplitudes: (k,) float64 weights, normalised so that the sum has unit variance.
    """

    waves: np.ndarray
    phases: np.ndarray
    amplitudes: np.ndarray
    _w32: np.ndarray = field(init=False, repr=False)
    _p32: np.ndarray = field(init=False, repr=False)
    _a32: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # float32 copies for evaluation: (3, k) angular wave vectors, phases, amplitudes.
        w32 = np.ascontiguousarray((2.0 * np.pi * np.asarray(self.waves)).T, dtype=np.float32)
        object.__setattr__(self, "_w32", w32)
        object.__setattr__(self, "_p32", np.asarray(self.phases, dtype=np.float32))
        object.__setattr__(self, "_a32", np.asarray(self.amplitudes, dtype=np.float32))

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Evaluate at (n, 3) float64 points (metres); returns (n,) float64 in (-1, 1).

        Evaluated in float32 (SIMD cosines, ~30x faster than float64): the phase error is
        about 1e-3 rad at 5 m from the origin, far below the texture's detail.
        """
        pts = np.asarray(points, dtype=np.float32)
        # einsum, not @: BLAS threads slow these thin products down (see parts.rows_times).
        arg = np.einsum("ij,jk->ik", pts, self._w32)
        arg += self._p32
        total = np.einsum("ij,j->i", np.cos(arg, out=arg), self._a32)
        return np.tanh(0.5 * total.astype(np.float64))


def wave_noise(
    seed: int, *, n_waves: int = 16, f_min: float = 20.0, f_max: float = 300.0, slope: float = 0.5
) -> WaveNoise:
    """A :class:`WaveNoise` with ``n_waves`` waves of frequency in ``[f_min, f_max]`` cycles/m.

    Deterministic in ``seed`` (numpy ``default_rng``).
    """
    rng = np.random.default_rng(seed)
    direction = rng.normal(size=(n_waves, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    freq = np.exp(rng.uniform(np.log(f_min), np.log(f_max), size=n_waves))
    amp = freq**-slope
    amp /= np.sqrt(0.5 * np.sum(amp**2))
    return WaveNoise(
        frozen(direction * freq[:, None]),
        frozen(rng.uniform(0.0, 2.0 * np.pi, size=n_waves)),
        frozen(amp),
    )


@dataclass(frozen=True, eq=False)
class PartNoise:
    """The three noise fields that texture one scene part.

    Attributes:
        fine: detail at 2.5 mm to 3 cm wavelength (stereo texture).
        coarse: blotches at 3 cm to 30 cm wavelength.
        hue: a second coarse field that shifts the colour.
    """

    fine: WaveNoise
    coarse: WaveNoise
    hue: WaveNoise


@lru_cache(maxsize=64)
def part_noise(texture_seed: int, part_index: int) -> PartNoise:
    """The noise fields of part ``part_index`` of a scene with ``texture_seed`` (cached)."""
    base = np.random.SeedSequence([int(texture_seed), int(part_index)]).generate_state(3)
    return PartNoise(
        fine=wave_noise(int(base[0]), n_waves=24, f_min=30.0, f_max=400.0, slope=0.3),
        coarse=wave_noise(int(base[1]), n_waves=12, f_min=3.0, f_max=30.0),
        hue=wave_noise(int(base[2]), n_waves=8, f_min=2.0, f_max=15.0),
    )


def mix(a: ArrayLike, b: ArrayLike, weight: np.ndarray) -> np.ndarray:
    """Linear blend of colours: (n, 3) ``a`` and ``b`` (or (3,)) with (n,) ``weight`` in [0, 1]."""
    w = np.clip(weight, 0.0, 1.0)[:, None]
    return np.asarray(a) * (1.0 - w) + np.asarray(b) * w

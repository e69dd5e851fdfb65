"""The soft PIP-DIP coupling of the long fingers: its ratio, its spread and its loss."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from coupled_ik.errors import CoupledIKError, UnknownNameError
from coupled_ik.naming import LONG_FINGERS

_DEG = math.pi / 180.0

ROBUST_LOSSES = (None, "cauchy", "huber")
"""The coupling priors: None (Gaussian) and the heavy-tailed ones (:class:`Coupling`)."""

DEFAULT_RATIO = 2.0 / 3.0
"""The population ratio of DIP to PIP flexion (dimensionless) of a long finger."""

DEFAULT_SIGMA_DEG = 15.0
"""The default coupling's spread (deg) of ``q_dip - ratio * q_pip`` (:data:`DEFAULT_COUPLING`)."""


@dataclasses.dataclass(frozen=True)
class Coupling:
    """Soft linear PIP-DIP coupling ``q_dip ~ ratio * q_pip`` of the long fingers.

    The prior on the residual ``e = q_dip - ratio * q_pip`` (rad) is Gaussian by default, a
    cost ``w e^2`` with ``w = 1/sigma^2``. A Gaussian prior overrules measured data the more
    the posture departs from the ratio line (a pinch with the DIP extended, an isolated DIP
    bend). ``robust`` makes it heavy-tailed: with ``k = scale * sigma``,

    - ``"cauchy"``: cost ``w k^2 log(1 + (e/k)^2)``; IRLS weight ``w / (1 + (e/k)^2)``;
    - ``"huber"``: cost ``w e^2`` for ``|e| <= k``, ``w (2 k |e| - k^2)`` beyond; IRLS weight
      ``w min(1, k/|e|)``.

    Both are quadratic (the Gaussian) for ``|e| << k``. The solvers minimize them by
    iteratively reweighted least squares: before every Gauss-Newton step the coupling's
    weight is set from the residual at the current posture (:meth:`irls_weight`).

    The field defaults are the estimator's default prior, :data:`DEFAULT_COUPLING` (Cauchy,
    sigma 15 deg, scale 0.5), so that ``Coupling(ratio=0.7)`` changes only the ratio; pass
    ``robust=None`` for a Gaussian prior (``Coupling(sigma_deg=30, robust=None)``).

    Attributes:
        ratio: one ratio for all long fingers, or ``{finger: ratio}`` (others
            :data:`DEFAULT_RATIO`); each in [0, 2].
        sigma_deg: standard deviation (deg) of ``q_dip - ratio * q_pip``; smaller is stiffer.
            0 < sigma; ``math.inf`` is the same as no coupling. One sigma for all long
            fingers, or ``{finger: sigma}`` (others 15 deg), as a learned coupling has
            (:func:`~coupled_ik.ik.adaptive.estimate_coupling`); the per-finger values are
            read with :meth:`sigmas`, :meth:`weight_of`, :meth:`knee_of`.
        robust: None (Gaussian), ``"cauchy"`` or ``"huber"``.
        scale: where a robust prior departs from the Gaussian, in units of ``sigma_deg``
            (``k = scale * sigma``); 0 < scale < inf. Ignored without ``robust``.
    """

    ratio: float | Mapping[str, float] = DEFAULT_RATIO
    sigma_deg: float | Mapping[str, float] = DEFAULT_SIGMA_DEG
    robust: str | None = "cauchy"
    scale: float = 0.5

    def __post_init__(self):
        for f, s in self.sigmas().items():
            if not s > 0:
                raise CoupledIKError(f"Coupling: sigma_deg for {f} must be > 0, got {s}")
        if self.robust not in ROBUST_LOSSES:
            valid = ", ".join(repr(x) for x in ROBUST_LOSSES)
            raise CoupledIKError(f"Coupling: robust must be one of {valid}, got {self.robust!r}")
        if not (self.scale > 0 and math.isfinite(self.scale)):
            raise CoupledIKError(f"Coupling: scale must be > 0 and finite, got {self.scale}")
        for f, r in self.ratios().items():
            if not (math.isfinite(r) and 0.0 <= r <= 2.0):
                raise CoupledIKError(f"Coupling: ratio for {f} must be in [0, 2], got {r}")

    def ratios(self) -> dict[str, float]:
        """``{finger: ratio}`` for every long finger."""
        base = dict.fromkeys(LONG_FINGERS, DEFAULT_RATIO)
        if isinstance(self.ratio, Mapping):
            for f in self.ratio:
                if f not in LONG_FINGERS:
                    raise UnknownNameError("finger in Coupling.ratio", f, LONG_FINGERS)
            base.update({f: float(self.ratio[f]) for f in LONG_FINGERS if f in self.ratio})
        else:
            base = dict.fromkeys(LONG_FINGERS, float(self.ratio))
        return base

    def sigmas(self) -> dict[str, float]:
        """``{finger: sigma_deg}`` for every long finger."""
        if not isinstance(self.sigma_deg, Mapping):
            return dict.fromkeys(LONG_FINGERS, float(self.sigma_deg))
        for f in self.sigma_deg:
            if f not in LONG_FINGERS:
                raise UnknownNameError("finger in Coupling.sigma_deg", f, LONG_FINGERS)
        return {f: float(self.sigma_deg.get(f, DEFAULT_SIGMA_DEG)) for f in LONG_FINGERS}

    @property
    def per_finger(self) -> bool:
        """True where the fingers have sigmas of their own (``sigma_deg`` a mapping)."""
        return isinstance(self.sigma_deg, Mapping)

    def _one_sigma(self, what: str) -> float:
        if self.per_finger:
            raise CoupledIKError(
                f"Coupling.{what}: this coupling has a sigma per finger; use {what}_of(finger)"
            )
        return float(self.sigma_deg)

    def weight_of(self, finger: str) -> float:
        """Inverse variance (1/rad^2) of ``finger``'s coupling residual."""
        s = self.sigmas()[finger]
        return 0.0 if math.isinf(s) else 1.0 / (s * _DEG) ** 2

    def knee_of(self, finger: str) -> float:
        """``k = scale * sigma`` (rad) of ``finger``: where a robust loss departs from the
        Gaussian."""
        return self.scale * self.sigmas()[finger] * _DEG

    @property
    def weight(self) -> float:
        """Inverse variance (1/rad^2) of the coupling residual (one sigma for all fingers)."""
        s = self._one_sigma("weight")
        return 0.0 if math.isinf(s) else 1.0 / (s * _DEG) ** 2

    @property
    def is_robust(self) -> bool:
        """True if the solvers must reweight the coupling (a robust loss with a weight)."""
        return self.robust is not None and any(self.weight_of(f) > 0 for f in LONG_FINGERS)

    @property
    def knee(self) -> float:
        """``k = scale * sigma`` (rad), where a robust loss departs from the Gaussian (one
        sigma for all fingers)."""
        return self.scale * self._one_sigma("knee") * _DEG

    def irls_weight(self, residual: Any, finger: str | None = None) -> Any:
        """The coupling's weight (1/rad^2) at a residual ``q_dip - ratio * q_pip`` (rad) of
        ``finger`` (None: the one sigma of all): the constant weight without ``robust``,
        else its IRLS reweighting. ``residual`` a float (the solvers' frame by frame) or an
        array of them (the weights then an array of its shape, the same values)."""
        w = self.weight if finger is None else self.weight_of(finger)
        scalar = np.ndim(residual) == 0
        if self.robust is None or w == 0.0:
            return w if scalar else np.full(np.shape(residual), w)
        k = self.knee if finger is None else self.knee_of(finger)
        if self.robust == "cauchy":
            u = residual / k
            return w / (1.0 + u * u)
        if scalar:
            a = abs(residual)
            return w if a <= k else w * k / a
        a = np.abs(residual)
        with np.errstate(divide="ignore"):
            return np.where(a <= k, w, w * k / a)

    def cost(self, residual: float, finger: str | None = None) -> float:
        """The coupling's cost at a residual (rad) of ``finger`` (None: the one sigma of
        all), dimensionless: ``weight * residual^2`` without ``robust``, else the robust loss
        whose IRLS weight is :meth:`irls_weight`."""
        w = self.weight if finger is None else self.weight_of(finger)
        if self.robust is None or w == 0.0:
            return w * float(residual) ** 2
        k = self.knee if finger is None else self.knee_of(finger)
        if self.robust == "cauchy":
            return w * k * k * math.log1p((residual / k) ** 2)
        a = abs(residual)
        return w * a * a if a <= k else w * (2.0 * k * a - k * k)


DEFAULT_COUPLING = Coupling()
"""The estimator's default coupling: a Cauchy prior, sigma 15 deg near the ratio line, its knee
at 7.5 deg (``Coupling()``'s field defaults).

Why robust: a Gaussian prior stiff enough to hold the DIP where the data leave it free (near a
straight finger) overrules the data on postures off the ratio line (a pinch with the DIP
extended, an isolated DIP bend); the Cauchy tail lets those through. Why 15 deg: it is among
the best of the coupling sweeps at realistic sensor noise and the optimum is flat around it
(sigma 10 and 15 score alike), see ``benchmarks/results/accuracy.md`` (section "Sweep of the
coupling sigma and of robust priors"), ``benchmarks/results/accuracy_100hz/accuracy.md`` and
the joint sweep with the other priors, ``benchmarks/results/prior_grid.md``; the study replica
(``benchmarks/results/study_replica.md``) does not tell 10 from 15 apart.
"""

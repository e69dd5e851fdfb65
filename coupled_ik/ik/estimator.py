"""The MAP estimator: every term of the per-frame objective, its uncertainty and its loss.

Per frame the backends (:class:`~coupled_ik.ik.coupled.CoupledSolver` on PlaCo,
:class:`~coupled_ik.ik.qp.QPSolver` on ProxQP, the pink peer) minimize over the hand's joint
angles ``q`` (rad)::

    sum_f rho(|p_f(q) - p_f*| / sigma_pos)                      fingertip positions (Huber)
  + sum_f sum_axis (log(R_f*^T R_f(q))_axis)^2 / sigma_axis^2    orientations, per local axis
  + sum_f c((q_dip - r_f q_pip) / sigma_coupling)               PIP-DIP coupling (Coupling)
  + |q - q0|^2 / sigma_motion^2                                  temporal prior (warm starts)
  + eps |q - q_rest|^2                                           regularization
  subject to q_min <= q <= q_max                                 hard joint limits

An :class:`Estimator` holds that problem's configuration: each uncertainty with its unit in its
name, the losses, the temporal prior's law, and their checks, in one place. The backends take
one and derive their weights from it; what changes per frame (the warm start ``q0``, the frame
intervals it spans, the data's frame rate) is passed to each solve
(:class:`~coupled_ik.ik.sequence.FrameContext`), never set on a solver. See ``docs/solver.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import numbers
from collections.abc import Mapping
from typing import Any

from coupled_ik.errors import CoupledIKError
from coupled_ik.ik.coupling import DEFAULT_COUPLING, Coupling
from coupled_ik.ik.estimator_values import NOISE_FIELDS, coupling_spreads, noise_sigmas
from coupled_ik.naming import LONG_FINGERS

_DEG = math.pi / 180.0

AUTO = "auto"
"""``sigma_motion_deg="auto"``: the temporal prior follows the frame rate
(:func:`motion_sigma_deg`)."""

DEFAULT_FRAME_RATE_HZ = 100.0
"""The frame rate (Hz) assumed where the data's is not known: the glove's default (``--rate``,
:class:`~coupled_ik.drivers.serial.SerialSource`)."""

MOTION_SIGMA_AT_100HZ_DEG = 5.0
"""The temporal prior (deg per frame) at 100 frames/s; see :func:`motion_sigma_deg`."""

MOTION_RATE_EXPONENT = 1.0 / 3.0
"""How the temporal prior per frame scales with the frame interval; see
:func:`motion_sigma_deg`."""

DEFAULT_SIGMA_POSITION_MM = 1.0
"""The fingertip position uncertainty (mm): the order of the glove's fingertip error from
sensor noise at realistic levels (``benchmarks/results/accuracy.md``)."""

DEFAULT_POSITION_HUBER = 1.345
"""The Huber knee of the fingertip position residual, in units of ``sigma_position_mm``: the
textbook constant (95 % efficiency under Gaussian errors), not tuned on any benchmark.
Residuals up to the knee count fully; beyond it the pull grows linearly, so a fingertip the
hand cannot reach (glove slip, a mount that moved, a hand model a few mm off) does not trade
away the measured orientation (``benchmarks/results/study_replica.md``)."""

DEFAULT_SIGMA_ORIENTATION_DEG = 2.0
"""The uncertainty (deg) of the fingertip's rotation about its flexion axis, the best-measured
part of the glove's orientation. Chosen by the orientation sweeps of ``benchmarks/accuracy.py``
at 33 and 100 frames/s (``benchmarks/results/accuracy.md``, section "Sweep of the orientation
uncertainty", and ``benchmarks/results/accuracy_100hz/accuracy.md``), where it scores best or
ties; the joint sweep with the other priors agrees (``benchmarks/results/prior_grid.md``), and
it holds where the hand model and the glove are off (``benchmarks/results/study_replica.md``,
``benchmarks/results/hand_origins.md``)."""

DEFAULT_SIGMA_YAW_DEG = 30.0
"""The uncertainty (deg) of the fingertip's yaw (about the axis across the finger that is not
its flexion axis): loose, because the glove's split joint sits proximal of the MCP and cannot
follow the finger's yaw."""

DEFAULT_SIGMA_ROLL_DEG = DEFAULT_SIGMA_YAW_DEG
"""The uncertainty (deg) of the fingertip's roll about its long axis: the yaw's, so that the
two share one PlaCo task (:func:`orientation_layers`, a task less per digit and step). The
accuracy session cannot tell roll sigmas apart, 30 deg, 60 deg and roll ignored score alike
(``benchmarks/results/prior_grid.md``, section "The roll axis at the defaults")."""

DEFAULT_REGULARIZATION = 1e-6
"""The weight (1/rad^2) of ``|q - q_rest|^2``, ``q_rest = 0``: small enough not to bias a
determined joint, large enough to resolve what the data leave free."""

AXIS_LABELS = ("flexion", "yaw", "roll")
"""The fingertip's local axes of the orientation term, in the order of the ``sigma_*_deg``."""


def check_rate(rate_hz: float, what: str = "frame rate") -> None:
    """A frame rate (Hz) must be a finite number > 0."""
    if not (isinstance(rate_hz, numbers.Real) and rate_hz > 0 and math.isfinite(rate_hz)):
        raise CoupledIKError(f"{what} must be > 0 Hz and finite, got {rate_hz!r}")


def check_span(span: int) -> None:
    """A prior's span is a whole number of frame intervals >= 1."""
    if isinstance(span, bool) or not isinstance(span, numbers.Integral) or span < 1:
        raise CoupledIKError(f"prior span: a whole number of frames >= 1, got {span!r}")


def motion_sigma_deg(rate_hz: float) -> float:
    """The default temporal prior (deg per frame) for data at ``rate_hz`` frames/s::

        sigma = 5 deg * (100 Hz / rate) ** (1/3)

    (8.0 deg at 25 Hz, 7.2 at 33, 6.3 at 50, 5.0 at 100, 4.0 at 200, 3.1 at 400). On a warm
    start the joints are pulled towards ``q0`` (the previous frame's solution) with this
    standard deviation. Near a straight digit one combination of its flexions barely moves
    the fingertip (a singularity), and sensor noise moves the estimate along it freely; the
    prior holds it. The closer the frames, the less a joint moves between two of them and the
    more frames see the same noise: the best sigma per frame falls with the rate. The law is a
    fit to the best sigma per frame rate of ``benchmarks/prior_grid.py``
    (``benchmarks/results/prior_grid_motion_by_rate.md``, section "The best temporal prior
    per frame rate").
    """
    check_rate(rate_hz)
    return MOTION_SIGMA_AT_100HZ_DEG * (100.0 / rate_hz) ** MOTION_RATE_EXPONENT


DEFAULT_SIGMA_MOTION_DEG = motion_sigma_deg(DEFAULT_FRAME_RATE_HZ)
"""The temporal prior (deg per frame) at :data:`DEFAULT_FRAME_RATE_HZ`: 5 deg."""


def span_factor(frames: int, exponent: float = MOTION_RATE_EXPONENT) -> float:
    """How much wider the temporal prior is across ``frames`` frame intervals than across one:
    ``frames ** exponent``; by default ``frames ** (1/3)``, the law of :func:`motion_sigma_deg`
    (the best sigma per frame grows as the frame interval to the power 1/3), which
    ``benchmarks/results/gaps.md`` compares with other rules across gaps."""
    return frames**exponent


def orientation_layers(weights: tuple[float, float, float]) -> list[tuple[tuple[int, ...], float]]:
    """The fewest orientation tasks whose sum is ``sum_axis w_axis e_axis^2``.

    ``weights``: per local axis (flexion, yaw, roll) the inverse variance ``w_axis`` (0: the
    axis is ignored). An orientation task masked to a set of axes costs its weight times the
    sum of their squared errors, so the weights are laid in layers: the smallest positive
    weight on every axis that has one, the next level's excess on the axes that reach it, and
    so on; equal weights share a task. One task per distinct positive weight: with yaw and roll
    alike, a full-orientation task and a flexion task (each task costs a Jacobian per QP step).

    Returns:
        ``[(axes, weight)]``, axes as indices into ``weights``, weights > 0.
    """
    levels = sorted({w for w in weights if w > 0})
    layers, below = [], 0.0
    for level in levels:
        layers.append((tuple(i for i, w in enumerate(weights) if w >= level), level - below))
        below = level
    return layers


class _Unset:
    def __repr__(self) -> str:
        return "UNSET"


UNSET: Any = _Unset()
"""A backend's ``coupling`` argument when not given: the estimator's coupling stays."""


@dataclasses.dataclass(frozen=True)
class Estimator:
    """The configuration of the per-frame MAP problem (module docstring), checked on creation.

    Uncertainties are standard deviations in the units of their names; the backends use their
    inverse variances (metres and radians). Every field has the default the project ships;
    ``docs/solver.md`` says why each is what it is. An estimator is a value: a setting learned
    from data (a noise level from the residuals, a finger's coupling) is a new estimator
    (:meth:`replace`), and the backends derive every weight from the one they are given.

    Attributes:
        coupling: the PIP-DIP coupling (:class:`~coupled_ik.ik.coupling.Coupling`), or None
            to leave it out; default :data:`~coupled_ik.ik.coupling.DEFAULT_COUPLING`.
        sigma_position_mm: fingertip position uncertainty (mm), > 0.
        position_huber: the position residual's Huber knee in units of ``sigma_position_mm``
            (> 0, finite), or None for a Gaussian; default :data:`DEFAULT_POSITION_HUBER`.
        sigma_orientation_deg: uncertainty (deg) of the rotation about the fingertip's
            flexion axis, > 0; default :data:`DEFAULT_SIGMA_ORIENTATION_DEG`.
        sigma_yaw_deg: uncertainty (deg) about the yaw axis across the finger, > 0.
        sigma_roll_deg: uncertainty (deg) about the finger's long axis, > 0; ``math.inf``
            ignores it.
        sigma_motion_deg: the temporal prior towards ``q0`` on warm starts, deg per frame
            interval: a number (at every rate), ``"auto"`` (:func:`motion_sigma_deg` of the
            frame rate) or None (off: pure warm starts, as for exact targets). Across a gap of
            ``k`` invalid frames it widens by :func:`span_factor` of ``k + 1``.
        motion_gap_exponent: that widening, ``(k + 1) ** motion_gap_exponent`` (>= 0; default
            the rate law's 1/3, :data:`MOTION_RATE_EXPONENT`); None: no temporal prior on the
            first frame after a gap.
        frame_rate_hz: the data's frame rate (Hz) if known when the estimator is made; it
            then wins over the rate each solve is told. None: the solve's rate, else
            :data:`DEFAULT_FRAME_RATE_HZ`.
        regularization: weight (1/rad^2) of ``|q - q_rest|^2``, >= 0.
    """

    coupling: Coupling | None = DEFAULT_COUPLING
    sigma_position_mm: float = DEFAULT_SIGMA_POSITION_MM
    position_huber: float | None = DEFAULT_POSITION_HUBER
    sigma_orientation_deg: float = DEFAULT_SIGMA_ORIENTATION_DEG
    sigma_yaw_deg: float = DEFAULT_SIGMA_YAW_DEG
    sigma_roll_deg: float = DEFAULT_SIGMA_ROLL_DEG
    sigma_motion_deg: float | str | None = AUTO
    motion_gap_exponent: float | None = MOTION_RATE_EXPONENT
    frame_rate_hz: float | None = None
    regularization: float = DEFAULT_REGULARIZATION

    def __post_init__(self) -> None:
        problem = self._problem()
        if problem is not None:
            raise EstimatorError(*problem)

    def _problem(self) -> tuple[str, str] | None:
        """The first invalid field and what it must be, or None."""
        if self.coupling is not None and not isinstance(self.coupling, Coupling):
            return "coupling", f"must be a Coupling or None, got {type(self.coupling).__name__}"
        if not _positive(self.sigma_position_mm, finite=True):
            return "sigma_position_mm", f"must be > 0 and finite, got {self.sigma_position_mm!r}"
        for name in ("sigma_orientation_deg", "sigma_yaw_deg", "sigma_roll_deg"):
            if not _positive(getattr(self, name), finite=False):
                return name, f"must be > 0 (inf: the axis is ignored), got {getattr(self, name)!r}"
        if self.position_huber is not None and not _positive(self.position_huber, finite=True):
            return "position_huber", f"must be > 0 and finite, or None; got {self.position_huber!r}"
        m = self.sigma_motion_deg
        if not (m is None or m == AUTO or (not isinstance(m, str) and _positive(m, True))):
            return "sigma_motion_deg", f"must be a number > 0, None or 'auto', got {m!r}"
        g = self.motion_gap_exponent
        if g is not None and not (_positive(g, finite=True) or g == 0):
            return "motion_gap_exponent", f"must be >= 0 and finite, or None; got {g!r}"
        rate = self.frame_rate_hz
        if rate is not None and not _positive(rate, finite=True):
            return "frame_rate_hz", f"must be > 0 and finite, or None; got {rate!r}"
        r = self.regularization
        if not (isinstance(r, numbers.Real) and r >= 0 and math.isfinite(r)):
            return "regularization", f"must be >= 0 and finite, got {r!r}"
        return None

    # -- the weights (inverse variances, metres and radians) -------------------------------
    @property
    def w_position(self) -> float:
        """Inverse variance (1/m^2) of a fingertip position component."""
        return 1.0 / (self.sigma_position_mm * 1e-3) ** 2

    @property
    def position_knee_m(self) -> float | None:
        """The Huber knee of the position residual (m), None for a Gaussian."""
        if self.position_huber is None:
            return None
        return self.position_huber * self.sigma_position_mm * 1e-3

    @property
    def w_axis(self) -> tuple[float, float, float]:
        """Inverse variances (1/rad^2) of the flexion, yaw and roll errors (0: ignored)."""
        return (
            _inverse_variance(self.sigma_orientation_deg),
            _inverse_variance(self.sigma_yaw_deg),
            _inverse_variance(self.sigma_roll_deg),
        )

    @property
    def has_motion_prior(self) -> bool:
        return self.sigma_motion_deg is not None

    def rate_hz(self, told: float | None = None) -> float:
        """The frame rate (Hz) the prior follows: :attr:`frame_rate_hz` if given, else the
        rate a caller was ``told`` (from the data's timestamps), else the default."""
        if self.frame_rate_hz is not None:
            return float(self.frame_rate_hz)
        if told is None:
            return DEFAULT_FRAME_RATE_HZ
        check_rate(told)
        return float(told)

    def motion_sigma(self, rate_hz: float | None = None) -> float | None:
        """The temporal prior (deg per frame interval) at a frame rate (:meth:`rate_hz`);
        None without the prior."""
        sigma = self.sigma_motion_deg
        if sigma is None:
            return None
        if sigma == AUTO:
            return motion_sigma_deg(self.rate_hz(rate_hz))
        if rate_hz is not None:
            check_rate(rate_hz)
        return float(sigma)

    def motion_weight(self, rate_hz: float | None = None, span: int = 1) -> float | None:
        """Inverse variance (1/rad^2) of the temporal prior across ``span`` frame intervals
        (1: consecutive frames; ``k + 1`` after ``k`` invalid frames); None without it."""
        sigma = self.motion_sigma_across(rate_hz, span)
        return None if sigma is None else 1.0 / (sigma * _DEG) ** 2

    def motion_sigma_across(self, rate_hz: float | None = None, span: int = 1) -> float | None:
        """The temporal prior (deg) across ``span`` frame intervals at a frame rate; None
        without the prior (or across a gap with ``motion_gap_exponent=None``)."""
        check_span(span)
        sigma = self.motion_sigma(rate_hz)
        if sigma is None or span == 1:
            return sigma
        if self.motion_gap_exponent is None:
            return None
        return sigma * span_factor(span, self.motion_gap_exponent)

    # -- making one ------------------------------------------------------------------------
    def replace(self, **changes: Any) -> Estimator:
        """A copy with some fields changed (checked again)."""
        _check_names(type(self).__name__, changes)
        return dataclasses.replace(self, **changes)

    @classmethod
    def resolve(
        cls,
        who: str,
        estimator: Estimator | None,
        coupling: Coupling | None = UNSET,
        settings: Mapping[str, Any] | None = None,
        default: Estimator | None = None,
    ) -> Estimator:
        """What a backend ``who`` solves: ``estimator`` (or ``default``, or ``Estimator()``)
        with the ``coupling`` and the fields of ``settings`` given to the backend."""
        base = estimator if estimator is not None else default or cls()
        if not isinstance(base, Estimator):
            raise CoupledIKError(f"{who}: estimator must be an Estimator, got {type(base)!r}")
        changes = dict(settings or {})
        if coupling is not UNSET:
            changes["coupling"] = coupling
        if not changes:
            return base
        _check_names(who, changes)
        try:
            return dataclasses.replace(base, **changes)
        except EstimatorError as exc:
            raise EstimatorError(exc.field, exc.text, who) from None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Estimator:
        """The estimator asked for on the command line (``cli.common.add_solver_arguments``);
        an option not given keeps its default, a bad value is an error naming the option."""
        kw: dict[str, Any] = {}
        for field, option in _OPTIONS.items():
            value = getattr(args, option.lstrip("-").replace("-", "_"), None)
            if value is not None:
                kw[field] = value
        if "position_huber" in kw:
            kw["position_huber"] = number_or_none(kw["position_huber"], "--position-huber")
        if getattr(args, "no_motion_prior", False):
            if "sigma_motion_deg" in kw:
                raise CoupledIKError("--sigma-motion-deg and --no-motion-prior exclude each other")
            kw["sigma_motion_deg"] = None
        kw.update(_noise_numbers(args, kw))
        if getattr(args, "no_coupling", False):
            for option in COUPLING_OPTIONS:
                if getattr(args, option[2:].replace("-", "_"), None) is not None:
                    raise CoupledIKError(f"{option} and --no-coupling exclude each other")
        try:
            kw["coupling"] = None if getattr(args, "no_coupling", False) else _coupling(args)
            return cls(**kw)
        except EstimatorError as exc:
            option = _OPTIONS.get(exc.field, "solver options")
            raise CoupledIKError(f"{option}: {exc.field} {exc.text}") from None


class EstimatorError(CoupledIKError):
    """An :class:`Estimator` field out of its range: ``field`` names it, ``text`` says what it
    must be; the message names who was given it (the Estimator, a backend)."""

    def __init__(self, field: str, text: str, who: str = "Estimator"):
        self.field = field
        self.text = text
        super().__init__(f"{who}: {field} {text}")


_OPTIONS = {
    "sigma_position_mm": "--sigma-position-mm",
    "position_huber": "--position-huber",
    "sigma_orientation_deg": "--sigma-orientation-deg",
    "sigma_motion_deg": "--sigma-motion-deg",
}
"""The command line's option per Estimator field (``cli.common.add_solver_arguments``)."""

COUPLING_OPTIONS = (
    "--coupling-ratio",
    "--coupling-sigma",
    "--coupling-robust",
    "--coupling-scale",
    "--coupling",
)
"""The command-line options that shape the coupling."""

ESTIMATOR_OPTIONS = (
    *COUPLING_OPTIONS,
    "--no-coupling",
    "--sigma-position-mm",
    "--sigma-orientation-deg",
    "--sigma-motion-deg",
    "--position-huber",
    "--no-motion-prior",
    "--noise",
)
"""Every command-line option that configures the Estimator (only the coupled solver has one)."""


def _coupling(args: argparse.Namespace) -> Coupling:
    """The coupling of the ``--coupling-*`` options, the default's where not given."""
    kw: dict[str, Any] = {}
    ratio = getattr(args, "coupling_ratio", None)
    if ratio:
        if len(ratio) not in (1, 4):
            raise CoupledIKError(
                "--coupling-ratio takes one value or four "
                f"(index middle ring little), got {len(ratio)}"
            )
        kw["ratio"] = ratio[0] if len(ratio) == 1 else dict(zip(LONG_FINGERS, ratio))
    if getattr(args, "coupling_sigma", None) is not None:
        kw["sigma_deg"] = args.coupling_sigma
    given = getattr(args, "coupling", None)
    if given is not None and given != AUTO:
        if "sigma_deg" in kw:
            raise CoupledIKError("--coupling DEG and --coupling-sigma exclude each other")
        kw["sigma_deg"] = coupling_spreads(given)
    robust = getattr(args, "coupling_robust", None)
    if robust is not None:
        kw["robust"] = None if robust == "none" else robust
    if getattr(args, "coupling_scale", None) is not None:
        kw["scale"] = args.coupling_scale
    try:
        return dataclasses.replace(DEFAULT_COUPLING, **kw)
    except CoupledIKError as exc:
        raise CoupledIKError(f"coupling options: {exc}") from None


def _noise_numbers(args: argparse.Namespace, kw: Mapping[str, Any]) -> dict[str, float]:
    """The sigmas of ``--noise MM,DEG`` or ``MM,FLEX,YAW,ROLL``
    (:func:`~coupled_ik.ik.estimator_values.noise_sigmas`); ``{}`` for ``auto`` or without it."""
    given = getattr(args, "noise", None)
    if given is None or given == AUTO:
        return {}
    for field in NOISE_FIELDS[:2]:
        if field in kw:
            raise CoupledIKError(f"--noise MM,DEG and {_OPTIONS[field]} exclude each other")
    return noise_sigmas(given)


def _inverse_variance(sigma_deg: float) -> float:
    """``1 / sigma^2`` (1/rad^2) of a sigma in degrees; 0 for an infinite sigma."""
    return 0.0 if math.isinf(sigma_deg) else 1.0 / (sigma_deg * _DEG) ** 2


def _positive(x: Any, finite: bool) -> bool:
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        return False
    return x > 0 and (math.isfinite(x) or not finite)


def _check_names(who: str, changes: Mapping[str, Any]) -> None:
    fields = [f.name for f in dataclasses.fields(Estimator)]
    for name in changes:
        if name not in fields:
            raise CoupledIKError(
                f"{who}: unknown estimator setting {name!r}; valid: {', '.join(fields)}"
            )


def number_or_none(text: Any, option: str) -> float | None:
    """An option's value that is a number or ``none`` (None); else an error naming it."""
    if not isinstance(text, str):
        return text
    if text.strip().lower() == "none":
        return None
    try:
        return float(text)
    except ValueError:
        raise CoupledIKError(f"{option}: expected a number or none, got {text!r}") from None

"""Behaviour modes of paper Table I, their parameter domains, and validation.

========  ==========================================================  ===================
mode      parameters (units)                                          training domain
========  ==========================================================  ===================
pace      ``v``: heading speed (m/s)                                  v ∈ [0, 1.5]
jump      ``w``: horizontal jump length, ``h``: terrain height        w ∈ [0.3, 0.6],
          change from take-off to landing (m)                         h ∈ [-0.35, 0.35]
leap      ``w``: approach distance to the gap edge, ``d``: gap        w ∈ [0.3, 0.6],
          length to leap over (m)                                     d ∈ [0.2, 0.35]
flip      ``direction`` ∈ {front, back, left, right}, ``h``: fall     h ∈ [1.0, 1.75]
          height = platform height above the landing ground (m)
settle    ``v``: touchdown heading speed to be driven to zero (m/s)   v ∈ [-2, 2]
========  ==========================================================  ===================

Which task uses which modes is the tasks' business (:mod:`ogmp.tasks`): parkour paces, jumps and
leaps; the dive flips and settles.

The domains follow the task distributions of the paper's code (``shared/reference/facts.md`` §3):
blocks 0.2-0.35 m high reached 0.45 m ahead, gaps 0.2-0.35 m long starting 0.3-0.6 m ahead,
platforms 1.0-1.75 m high. Parameters outside the domain are allowed (the mode-parameter heatmaps
test out-of-domain variants) unless ``strict=True``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = [
    "FLIP_DIRECTIONS",
    "FLIP_VECTORS",
    "MODES",
    "ModeCommand",
    "ModeSpec",
    "ParamSpec",
    "discretize_mode",
    "get_mode",
    "sample_params",
    "validate_params",
]

#: direction of travel of each flip in the heading frame (x forward, y left); the flip axis is
#: ``z × direction`` (front = +y, back = -y, left = -x, right = +x)
FLIP_VECTORS: dict[str, tuple[float, float]] = {
    "front": (1.0, 0.0),
    "back": (-1.0, 0.0),
    "left": (0.0, 1.0),
    "right": (0.0, -1.0),
}
FLIP_DIRECTIONS: tuple[str, ...] = tuple(FLIP_VECTORS)


@dataclass(frozen=True)
class ParamSpec:
    """One mode parameter: a continuous interval ``[low, high]`` or a finite set of ``choices``.

    ``low``/``high`` bound the training domain (values outside it are allowed unless ``strict``);
    ``limits`` bound what the mode's plan can mean physically at all (always enforced).
    """

    name: str
    description: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None
    limits: tuple[float, float] = (-math.inf, math.inf)

    @property
    def is_discrete(self) -> bool:
        return self.choices is not None


@dataclass(frozen=True)
class ModeSpec:
    """A behaviour mode: its name, its parameters and what it does."""

    name: str
    params: tuple[ParamSpec, ...]
    description: str

    def param(self, name: str) -> ParamSpec:
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(name)


MODES: dict[str, ModeSpec] = {
    "pace": ModeSpec(
        "pace",
        (ParamSpec("v", "heading speed", "m/s", 0.0, 1.5, limits=(-5.0, 5.0)),),
        "hop forward along the heading at speed v over flat or level terrain",
    ),
    "jump": ModeSpec(
        "jump",
        (
            ParamSpec("w", "horizontal jump length", "m", 0.3, 0.6, limits=(0.0, 3.0)),
            ParamSpec("h", "terrain height change from take-off to landing", "m", -0.35, 0.35, limits=(-2.0, 2.0)),
        ),
        "jump w forward onto terrain h higher (onto a block) or lower (off a block)",
    ),
    "leap": ModeSpec(
        "leap",
        (
            ParamSpec("w", "approach distance from the CoM to the gap edge", "m", 0.3, 0.6, limits=(0.0, 3.0)),
            ParamSpec("d", "gap length to leap over", "m", 0.2, 0.35, limits=(0.0, 3.0)),
        ),
        "approach a gap w ahead and leap over its length d",
    ),
    "flip": ModeSpec(
        "flip",
        (
            ParamSpec("direction", "flip direction", "", choices=FLIP_DIRECTIONS),
            ParamSpec("h", "fall height (platform above landing ground)", "m", 1.0, 1.75, limits=(0.0, 10.0)),
        ),
        "take off from a platform, turn 2π about the direction's axis in flight, land",
    ),
    "settle": ModeSpec(
        "settle",
        (ParamSpec("v", "touchdown heading speed to drive to zero", "m/s", -2.0, 2.0, limits=(-10.0, 10.0)),),
        "land with the feet at the capture point, stop above them, level the body, stand nominally",
    ),
}


@dataclass(frozen=True)
class ModeCommand:
    """A mode with validated parameters, as carried by a :class:`~ogmp.oracles.Reference`."""

    mode: str
    params: Mapping[str, float | str]

    @property
    def spec(self) -> ModeSpec:
        return MODES[self.mode]

    def vector(self) -> np.ndarray:
        """A numeric encoding: continuous parameters as floats, discrete ones as choice indices."""
        out = []
        for p in self.spec.params:
            value = self.params[p.name]
            out.append(float(p.choices.index(value)) if p.is_discrete else float(value))
        return np.asarray(out)


def get_mode(mode: str) -> ModeSpec:
    """The :class:`ModeSpec` named ``mode``; ``ValueError`` naming the value if unknown."""
    if not isinstance(mode, str) or mode not in MODES:
        raise ValueError(f"mode: unknown mode {mode!r}; known modes are {sorted(MODES)}")
    return MODES[mode]


def validate_params(mode: str, params: Mapping[str, object] | None, *, strict: bool = False) -> dict[str, float | str]:
    """Check ``params`` for ``mode`` and return a clean dict.

    Raises ``ValueError`` naming the field and value for an unknown mode, parameters that are not a
    mapping, a missing, unknown, non-numeric or non-finite parameter, a discrete value outside its
    choices, a value outside the parameter's physical ``limits``, and (when ``strict``) a continuous
    value outside the training domain. ``settle`` may omit ``v`` (it is then taken from the state by
    the oracle and reported as ``nan`` until then).
    """
    spec = get_mode(mode)
    if params is not None and not isinstance(params, Mapping):
        raise ValueError(
            f"params: expected a mapping of parameter names to values for mode {mode!r} "
            f"(e.g. {{{', '.join(repr(p.name) + ': ...' for p in spec.params)}}}), got {params!r}"
        )
    params = dict(params or {})
    names = {p.name for p in spec.params}
    extra = set(params) - names
    if extra:
        raise ValueError(f"params: unknown parameter(s) {sorted(extra)} for mode {mode!r}; expected {sorted(names)}")
    clean: dict[str, float | str] = {}
    for p in spec.params:
        if p.name not in params:
            if mode == "settle" and p.name == "v":
                clean["v"] = math.nan
                continue
            raise ValueError(f"params.{p.name}: missing for mode {mode!r} ({p.description}, {p.unit})")
        value = params[p.name]
        if p.is_discrete:
            if value not in p.choices:
                raise ValueError(f"params.{p.name}: {value!r} is not one of {list(p.choices)}")
            clean[p.name] = str(value)
            continue
        try:
            number = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ValueError(f"params.{p.name}: expected a number in {p.unit}, got {value!r}") from None
        if not math.isfinite(number):
            raise ValueError(f"params.{p.name}: must be finite, got {number!r}")
        if not (p.limits[0] <= number <= p.limits[1]):
            raise ValueError(
                f"params.{p.name}: {number!r} {p.unit} is outside the limits {list(p.limits)} that mode {mode!r} "
                f"can plan ({p.description})"
            )
        clean[p.name] = number
    for p in spec.params:  # after every value is known to be plannable
        number = clean[p.name]
        if strict and not p.is_discrete and math.isfinite(number) and not (p.low <= number <= p.high):  # type: ignore[operator]
            raise ValueError(
                f"params.{p.name}: {number!r} {p.unit} is outside the training domain [{p.low}, {p.high}] "
                f"of mode {mode!r} (strict=True)"
            )
    return clean


def discretize_mode(mode: str, n_variants: int = 9) -> list[dict[str, float | str]]:
    """About ``n_variants`` parameter sets spanning the domain uniformly (paper: 9 per mode).

    One continuous parameter gives ``n_variants`` points; two give a ``k × k`` grid with
    ``k = round(sqrt(n_variants))``; a discrete parameter multiplies the rest by its choices.
    """
    spec = get_mode(mode)
    if n_variants < 1:
        raise ValueError(f"n_variants: must be >= 1, got {n_variants}")
    continuous = [p for p in spec.params if not p.is_discrete]
    discrete = [p for p in spec.params if p.is_discrete]
    per_axis = n_variants if len(continuous) <= 1 else max(1, round(n_variants ** (1 / len(continuous))))
    axes = [np.linspace(p.low, p.high, per_axis) if per_axis > 1 else [0.5 * (p.low + p.high)] for p in continuous]
    grids = np.meshgrid(*axes, indexing="ij") if axes else []
    points = (
        [
            dict(zip([p.name for p in continuous], map(float, vals), strict=True))
            for vals in zip(*(g.ravel() for g in grids), strict=True)
        ]
        if axes
        else [{}]
    )
    for p in discrete:
        points = [{**pt, p.name: c} for c in p.choices for pt in points]
    return points


def sample_params(mode: str, rng: np.random.Generator) -> dict[str, float | str]:
    """Parameters drawn uniformly from the training domain of ``mode``."""
    spec = get_mode(mode)
    out: dict[str, float | str] = {}
    for p in spec.params:
        out[p.name] = str(rng.choice(p.choices)) if p.is_discrete else float(rng.uniform(p.low, p.high))
    return out

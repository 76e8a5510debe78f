"""The registry of effects and the layout of the shared parameter vector ``theta``.

Every model shares one parameter vector ``theta``: the base parameters
(flick point and direction, inertia, mass, flick end time) followed by the
parameters of *every* registered effect.  An effect is "off" when its
parameters hold their neutral values (zero torque, unit scale, no lag, ...),
so one symbolic model serves every combination of effects: fitting an effect
means freeing its parameters, nothing is rebuilt.

The effects themselves are `kickflip.dynamics.effect.Effect` objects (the
library: `kickflip.dynamics.effect_library`); the model
(`kickflip.dynamics.model`) is assembled from the registry, so an effect
defined anywhere and registered here is simulated, fitted and diagnosed like
the library's own::

    from kickflip.dynamics.effects import extra_effects

    with extra_effects(MyEffect()):
        ...  # models, simulations and fits in here see MyEffect

`register` adds an effect for the rest of the process (before any model is
built is the natural place).  Functions that cache model-dependent CasADi
objects use `registry_cache`, so each registry has its own entries and
leaving `extra_effects` leaves nothing behind.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any, TypeVar

import numpy as np

from kickflip.dynamics.effect import CHANNELS, SENSOR_STAGES, SETTINGS, Effect, Param, ThetaView
from kickflip.dynamics.effect_library import BUILTIN_EFFECTS, CONTACT_SWITCH_WIDTH_S
from kickflip.dynamics.errors import InputError

__all__ = [
    "BASE_PARAMS",
    "CONTACT_SWITCH_WIDTH_S",
    "EFFECTS",
    "EFFECT_NAMES",
    "LAYOUT",
    "Effect",
    "EffectRegistry",
    "Param",
    "ParameterLayout",
    "effect_param_names",
    "extra_effects",
    "parse_effects",
    "register",
    "registry",
    "registry_cache",
    "typical_values",
]

BASE_PARAMS: tuple[Param, ...] = (
    Param("point_x_m", "m", 0.0895, -0.5, 0.5, 0.1, "flick point, body x"),
    Param("point_y_m", "m", 0.0425, -0.2, 0.2, 0.05, "flick point, body y"),
    Param("point_z_m", "m", 0.0, -0.1, 0.1, 0.01, "flick point, body z"),
    Param("dir_x", "1", 0.0, -1.0, 1.0, 1.0, "flick direction, world x (unit vector)"),
    Param("dir_y", "1", 0.0, -1.0, 1.0, 1.0, "flick direction, world y"),
    Param("dir_z", "1", -1.0, -1.0, 1.0, 1.0, "flick direction, world z"),
    Param("inertia_x_kgm2", "kg m^2", 3.6e-4, 1e-7, 10.0, 1e-3, "principal inertia, roll"),
    Param("inertia_y_kgm2", "kg m^2", 2.3e-3, 1e-7, 10.0, 1e-3, "principal inertia, pitch"),
    Param("inertia_z_kgm2", "kg m^2", 2.7e-3, 1e-7, 10.0, 1e-3, "principal inertia, yaw"),
    Param("mass_kg", "kg", 0.3, 1e-3, 100.0, 0.3, "board mass"),
    Param("flick_end_s", "s", 0.054, -10.0, 1e3, 0.1, "time the flick force ends"),
)

#: the names of the library's effects (`kickflip.dynamics.effect_library`)
EFFECT_NAMES: tuple[str, ...] = tuple(e.name for e in BUILTIN_EFFECTS)


class ParameterLayout:
    """Names, defaults, bounds and scales of the shared parameter vector ``theta``.

    Parameters
    ----------
    params : sequence of Param
        The base parameters, then every effect's, in ``theta`` order.
    n_base : int
        How many leading entries are base parameters.
    """

    def __init__(self, params: Sequence[Param], n_base: int) -> None:
        self.params: tuple[Param, ...] = tuple(params)
        self.names: tuple[str, ...] = tuple(p.name for p in self.params)
        self.index: dict[str, int] = {n: i for i, n in enumerate(self.names)}
        if len(self.index) != len(self.names):
            raise ValueError("parameter names must be unique")
        self.size = len(self.params)
        self.default = np.array([p.default for p in self.params], float)
        self.lower = np.array([p.lower for p in self.params], float)
        self.upper = np.array([p.upper for p in self.params], float)
        self.scale = np.array([p.scale for p in self.params], float)
        #: positions of every effect parameter (neutral = effect off)
        self.effect_index = np.arange(n_base, self.size, dtype=int)

    def __len__(self) -> int:
        return self.size

    def indices(self, names: Iterable[str]) -> list[int]:
        """Positions of ``names`` in theta."""
        return [self.index[n] for n in names]

    def vector(self, values: Mapping[str, float] | None = None, base: np.ndarray | None = None) -> np.ndarray:
        """A theta vector: ``base`` (default: neutral) with ``values`` overriding by name.

        Raises
        ------
        InputError
            For a name that is not a parameter.
        """
        theta = np.array(self.default if base is None else base, float, copy=True)
        for name, value in (values or {}).items():
            if name not in self.index:
                raise InputError(f"unknown model parameter {name!r}")
            theta[self.index[name]] = float(value)
        return theta

    def as_dict(self, theta: Sequence[float], names: Iterable[str] | None = None) -> dict[str, float]:
        """``name -> value`` of theta for ``names`` (default: all)."""
        names = self.names if names is None else tuple(names)
        return {n: float(theta[self.index[n]]) for n in names}

    def view(self, theta: Any) -> ThetaView:
        """Named access to ``theta`` (CasADi or numpy)."""
        return ThetaView(theta, self.index)


class EffectRegistry:
    """An ordered, validated set of effects and the parameter layout they make.

    Parameters
    ----------
    effects : iterable of Effect
        The effects, in ``theta`` order.

    Raises
    ------
    ValueError
        For a repeated name, a parameter not named ``"<effect>.*"``, an unknown channel or
        sensor stage, no model, or a look-alike pair described by both of its effects.
    """

    def __init__(self, effects: Iterable[Effect]) -> None:
        self._effects: dict[str, Effect] = {}
        for e in effects:
            _validate(e, self._effects)
            self._effects[e.name] = e
        params = list(BASE_PARAMS)
        for e in self._effects.values():
            params.extend(e.params)
        self.layout = ParameterLayout(params, len(BASE_PARAMS))

    def __getitem__(self, name: str) -> Effect:
        return self._effects[name]

    def __contains__(self, name: object) -> bool:
        return name in self._effects

    def __iter__(self) -> Iterator[str]:
        return iter(self._effects)

    def __len__(self) -> int:
        return len(self._effects)

    def __repr__(self) -> str:
        return f"EffectRegistry({', '.join(self._effects)})"

    def names(self) -> tuple[str, ...]:
        """The effect names, in ``theta`` order."""
        return tuple(self._effects)

    def describe(self) -> tuple[tuple[str, str], ...]:
        """``(name, one-line summary)`` of every effect, in ``theta`` order."""
        return tuple((e.name, e.summary) for e in self._effects.values())

    def effects(self) -> tuple[Effect, ...]:
        """The effect objects, in ``theta`` order."""
        return tuple(self._effects.values())

    def for_model(self, model: str) -> tuple[Effect, ...]:
        """The effects that apply to ``model``, in ``theta`` order."""
        return tuple(e for e in self._effects.values() if model in e.models)

    def for_setting(self, model: str, setting: str) -> tuple[Effect, ...]:
        """The effects of ``model`` that apply to recordings of ``setting`` (`Effect.applies_to`:
        ``"lab"`` or ``"street"``), in ``theta`` order.

        Raises
        ------
        InputError
            For a setting that is not one of `SETTINGS`.
        """
        if setting not in SETTINGS:
            raise InputError(f"unknown setting {setting!r}; choose from {', '.join(SETTINGS)}")
        return tuple(e for e in self.for_model(model) if setting in e.applies_to)

    def with_effects(self, *effects: Effect) -> EffectRegistry:
        """A new registry: these effects followed by ``effects``."""
        return EffectRegistry((*self._effects.values(), *effects))

    def input_delay_s(self, theta: Any) -> Any:
        """The delay of the force record behind the IMU clock (input channel), s.

        Parameters
        ----------
        theta : casadi.SX, casadi.MX or numpy.ndarray
            The parameter vector.

        Returns
        -------
        The sum of the input effects' delays (same type as an entry of theta), or 0.0.
        """
        view = self.layout.view(theta)
        terms = [d for e in self._effects.values() if (d := e.input_delay_s(view)) is not None]
        return functools.reduce(lambda a, b: a + b, terms) if terms else 0.0


def _validate(e: Effect, known: Mapping[str, Effect]) -> None:
    name = getattr(e, "name", None)
    if not isinstance(name, str) or not name or "." in name:
        raise ValueError(f"{e!r}: an effect needs a name without dots")
    missing = [a for a in ("channel", "summary", "description", "params") if not hasattr(e, a)]
    if missing:
        raise ValueError(f"effect {name!r} does not set {', '.join(missing)}")
    if name in known:
        raise ValueError(f"effect {name!r} is registered twice")
    if e.channel not in CHANNELS:
        raise ValueError(f"effect {name!r}: channel {e.channel!r} is not one of {', '.join(CHANNELS)}")
    if e.channel == "sensor" and e.sensor_stage not in SENSOR_STAGES:
        raise ValueError(f"effect {name!r}: sensor stage {e.sensor_stage!r} is not one of {SENSOR_STAGES}")
    if not e.models or not all(isinstance(m, str) for m in e.models):
        raise ValueError(f"effect {name!r}: models {e.models!r} must be a tuple of model names")
    if not e.applies_to or not set(e.applies_to) <= set(SETTINGS):
        raise ValueError(f"effect {name!r}: applies_to {e.applies_to!r} must name settings among {SETTINGS}")
    for p in e.params:
        if not p.name.startswith(name + "."):
            raise ValueError(f"effect {name!r}: parameter {p.name!r} must be named '{name}.*'")
        if not p.lower <= p.default <= p.upper:
            raise ValueError(f"effect {name!r}: neutral value of {p.name!r} outside its bounds")
    for other in e.separated_from:
        if other in known and name in known[other].separated_from:
            raise ValueError(f"the measurement separating {name!r} and {other!r} is given by both")


_current = EffectRegistry(BUILTIN_EFFECTS)


def registry() -> EffectRegistry:
    """The registry in use: the library plus any effect registered since."""
    return _current


def register(effect: Effect) -> None:
    """Add ``effect`` to the registry for the rest of the process (its parameters follow the others').

    Raises
    ------
    ValueError
        If it does not validate (`EffectRegistry`).
    """
    global _current
    _current = _current.with_effects(effect)


@contextmanager
def extra_effects(*effects: Effect) -> Iterator[EffectRegistry]:
    """Use the registry plus ``effects`` inside a ``with`` block, the previous one after it.

    Yields
    ------
    EffectRegistry
        The registry in use inside the block.
    """
    global _current
    before = _current
    _current = before.with_effects(*effects)
    try:
        yield _current
    finally:
        _current = before


F = TypeVar("F", bound=Callable[..., Any])


def registry_cache(maxsize: int | None = 128) -> Callable[[F], F]:
    """`functools.lru_cache` with the registry in use as part of the key.

    For functions whose result depends on the model (its size of ``theta``, its terms):
    every registry gets its own entries, so an effect registered in `extra_effects` never
    reaches a function cached outside the block, nor the other way round.
    """

    def decorate(fn: F) -> F:
        @functools.lru_cache(maxsize)
        def keyed(reg: EffectRegistry, *args: Any, **kwargs: Any) -> Any:
            return fn(*args, **kwargs)

        @functools.wraps(fn)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            return keyed(_current, *args, **kwargs)

        wrapper.cache_clear = keyed.cache_clear  # type: ignore[attr-defined]
        wrapper.cache_info = keyed.cache_info  # type: ignore[attr-defined]
        return wrapper  # type: ignore[return-value]

    return decorate


def _current_layout_attribute(name: str) -> Any:
    return property(lambda self: getattr(_current.layout, name), doc=f"`ParameterLayout.{name}` in use")


class _CurrentLayout:
    """`ParameterLayout` of the registry in use (`registry().layout`), under one fixed name."""

    params = _current_layout_attribute("params")
    names = _current_layout_attribute("names")
    index = _current_layout_attribute("index")
    size = _current_layout_attribute("size")
    default = _current_layout_attribute("default")
    lower = _current_layout_attribute("lower")
    upper = _current_layout_attribute("upper")
    scale = _current_layout_attribute("scale")
    effect_index = _current_layout_attribute("effect_index")
    indices = _current_layout_attribute("indices")
    vector = _current_layout_attribute("vector")
    as_dict = _current_layout_attribute("as_dict")
    view = _current_layout_attribute("view")

    def __len__(self) -> int:
        return _current.layout.size


class _CurrentEffects(Mapping[str, Effect]):
    """The effects of the registry in use, name -> `Effect` (read-only)."""

    def __getitem__(self, name: str) -> Effect:
        return _current[name]

    def __iter__(self) -> Iterator[str]:
        return iter(_current)

    def __len__(self) -> int:
        return len(_current)


#: the layout of ``theta`` for the registry in use
LAYOUT = _CurrentLayout()
#: the registered effects, name -> Effect
EFFECTS: Mapping[str, Effect] = _CurrentEffects()


def parse_effects(text: str | Sequence[str] | None, model: str = "rigid") -> tuple[str, ...]:
    """Parse ``"a,b"`` (or a sequence) into validated effect names, in order, no repeats.

    Raises
    ------
    InputError
        For an unknown effect or one that does not apply to ``model``.
    """
    if text is None:
        return ()
    items = [s.strip() for s in text.split(",")] if isinstance(text, str) else [str(s).strip() for s in text]
    out: list[str] = []
    for name in items:
        if not name:
            continue
        if name not in _current:
            raise InputError(f"unknown effect {name!r}; known effects: {', '.join(_current.names())}")
        if model not in _current[name].models:
            raise InputError(f"effect {name!r} applies only to model(s) {', '.join(_current[name].models)}")
        if name not in out:
            out.append(name)
    return tuple(out)


def effect_param_names(effects: Iterable[str]) -> tuple[str, ...]:
    """All parameter names of the given effects, in the given effects' order."""
    names: list[str] = []
    for e in effects:
        names.extend(_current[e].param_names)
    return tuple(names)


def typical_values(effect: str, flick_end_s: float) -> dict[str, float]:
    """Plausible 'on' values of an effect (``simulate --effects``) when no fitted values are
    given: sizes seen on the seed paper's board (`Effect.typical_values`)."""
    return _current[effect].typical_values(flick_end_s)

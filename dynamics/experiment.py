"""The experiment file (spec section 4) as frozen dataclasses, validated.

Units are in the field names; angles in the file are degrees, vectors are
lists of three numbers.  The flick point is in the body frame (from the centre
of mass), the flick direction in the world frame (normalised when read).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from kickflip.dynamics.board import PRESETS, Board, check_real_board
from kickflip.dynamics.errors import InputError
from kickflip.dynamics.trick_kinds import PLAN_KINDS, STANCES

DEFAULT_FORCE_N = 5.0
DEFAULT_START_S = 0.029
DEFAULT_DURATION_S = 0.025


@dataclass(frozen=True)
class Flick:
    """The flick: a force of magnitude ``force_N`` along the world-frame unit
    vector ``direction``, applied at the body-frame point ``point_m``, as a
    rectangular pulse from ``start_s`` for ``duration_s`` (used when the
    recording has no force column, and by ``simulate`` and ``plan``)."""

    point_m: tuple[float, float, float] = (0.0895, 0.0425, 0.0)
    direction: tuple[float, float, float] = (0.0, 0.0, -1.0)
    force_N: float = DEFAULT_FORCE_N
    start_s: float = DEFAULT_START_S
    duration_s: float = DEFAULT_DURATION_S

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s


@dataclass(frozen=True)
class Sensor:
    """The IMU: position in the body frame, full-scale ranges and output delay.

    ``delay_ms``: how long the readings lag the motion, ms (each sample logged at
    ``t`` shows the board at ``t - delay``).  On the MPU6050 it is the group delay
    of the digital low-pass filter set in register 26 (datasheet: gyro 0.98, 1.9,
    2.8, 4.8, 8.3, 13.4, 18.6 ms for ``DLPF_CFG`` 0-6); at 2000 deg/s every
    millisecond uncompensated is 2 deg of attitude error.  The estimators return
    the attitude at the logged times, compensated.
    """

    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_range_dps: float = 2000.0
    accel_range_g: float = 16.0
    delay_ms: float = 0.0
    #: the board's x, y, z as signed sensor axes (``[sensor] axes``, e.g. ``("-z", "x", "-y")``)
    axes: tuple[str, str, str] = ("x", "y", "z")

    @property
    def gyro_lsb_per_dps(self) -> float:
        """MPU6050 sensitivity: 16.4 LSB per deg/s at +-2000 deg/s, scaled."""
        return 16.4 * 2000.0 / self.gyro_range_dps

    @property
    def accel_lsb_per_g(self) -> float:
        """MPU6050 sensitivity: 2048 LSB per g at +-16 g, scaled."""
        return 2048.0 * 16.0 / self.accel_range_g


#: the signed sensor axes ``[sensor] axes`` may name
AXIS_NAMES = ("x", "y", "z", "-x", "-y", "-z", "+x", "+y", "+z")


@dataclass(frozen=True)
class Rider:
    """The rider: ``stance`` "regular" (a kickflip turns negative about the board's x, the nose)
    or "goofy" (mirrored)."""

    stance: str = "regular"


@dataclass(frozen=True)
class Initial:
    """Initial attitude (ZYX Euler angles, degrees); the board starts at rest."""

    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0


@dataclass(frozen=True)
class PlanBounds:
    """Bounds and target of ``kickflip plan``.

    ``kind`` (None: the roll target alone) names the trick the plan aims for
    (`dynamics.trick_kinds`); the ``scoop_*`` bounds are those of the back foot's scoop, the second
    force of a shove-it, varial or tre flip: its peak force, its point on the tail (body x), the
    cone of its direction about the world's lateral axis, and the ranges of its start and duration.
    """

    force_max_N: float = 10.0
    x_range_m: tuple[float, float] = (0.06, 0.13)
    y_range_m: tuple[float, float] = (0.0, 0.06)
    cone_deg: float = 30.0
    target_time_s: float = 0.329
    target_roll_deg: float = -360.0
    kind: str | None = None
    scoop_force_max_N: float = 10.0
    scoop_x_range_m: tuple[float, float] = (-0.13, -0.06)
    scoop_cone_deg: float = 30.0
    scoop_start_range_s: tuple[float, float] = (0.0, 0.06)
    scoop_duration_range_s: tuple[float, float] = (0.01, 0.06)


#: the ``[plan]`` defaults of a ``[board] preset`` (others: `PlanBounds`' own, the seed paper's lab).
#: The street board (0.80 m x 0.21 m, 2.4 kg): the toe anywhere across the front half of the deck
#: between the front truck and the nose's kick (both edges: a kickflip's heel side and a
#: heelflip's toe side), up to a foot's push; the scoop on the tail behind the back truck; the
#: target where a street trick lands, 0.35 s after the flick starts
PLAN_PRESETS: dict[str, PlanBounds] = {
    "street": PlanBounds(
        force_max_N=400.0,
        x_range_m=(0.10, 0.33),
        y_range_m=(-0.105, 0.105),
        cone_deg=30.0,
        target_time_s=0.379,
        target_roll_deg=-360.0,
        scoop_force_max_N=400.0,
        scoop_x_range_m=(-0.38, -0.19),
        scoop_cone_deg=30.0,
        scoop_start_range_s=(0.0, 0.08),
        scoop_duration_range_s=(0.02, 0.08),
    ),
}


@dataclass(frozen=True)
class Experiment:
    """One experiment file: board, flick, sensor, initial attitude, plan bounds."""

    board: Board
    flick: Flick = field(default_factory=Flick)
    sensor: Sensor = field(default_factory=Sensor)
    initial: Initial = field(default_factory=Initial)
    plan: PlanBounds = field(default_factory=PlanBounds)
    source: str = "<defaults>"
    #: keys given explicitly in [flick] (force_N, start_s, duration_s)
    flick_keys: frozenset[str] = frozenset()
    #: the [board] preset the board's missing values came from (None: every value given)
    board_preset: str | None = None
    rider: Rider = field(default_factory=Rider)
    #: keys given explicitly in [sensor] (``position_m`` absent: estimated from free flight)
    sensor_keys: frozenset[str] = frozenset()

    def with_flick(self, **changes: Any) -> Experiment:
        """A copy with some flick fields changed (validated again)."""
        flick = replace(self.flick, **changes)
        _check_flick(flick, self.board, self.source)
        return replace(self, flick=flick)


# --------------------------------------------------------------------------- parsing


def _where(source: str, section: str, key: str) -> str:
    return f"{source}: [{section}] {key}"


def _number(table: dict, section: str, key: str, source: str, default: float | None) -> float:
    if key not in table:
        if default is None:
            raise InputError(f"{_where(source, section, key)} is missing")
        return float(default)
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{_where(source, section, key)} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{_where(source, section, key)} must be finite, got {value}")
    return value


def _vector(table: dict, section: str, key: str, source: str, n: int, default: tuple | None) -> tuple:
    if key not in table:
        if default is None:
            raise InputError(f"{_where(source, section, key)} is missing")
        return tuple(float(v) for v in default)
    value = table[key]
    if not isinstance(value, list) or len(value) != n:
        raise InputError(f"{_where(source, section, key)} must be a list of {n} numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
            raise InputError(f"{_where(source, section, key)} must hold finite numbers, got {value!r}")
        out.append(float(v))
    return tuple(out)


def _section(data: dict, name: str, source: str, required: bool) -> dict:
    if name not in data:
        if required:
            raise InputError(f"{source}: section [{name}] is missing")
        return {}
    table = data[name]
    if not isinstance(table, dict):
        raise InputError(f"{source}: [{name}] must be a table")
    return table


_KNOWN = {
    "board": {"length_m", "width_m", "mass_kg", "inertia_kgm2", "preset"},
    "flick": {"point_m", "direction", "force_N", "start_s", "duration_s"},
    "sensor": {"position_m", "gyro_range_dps", "accel_range_g", "delay_ms", "axes"},
    "rider": {"stance"},
    "initial": {"roll_deg", "pitch_deg", "yaw_deg"},
    "plan": {
        "force_max_N",
        "x_range_m",
        "y_range_m",
        "cone_deg",
        "target_time_s",
        "target_roll_deg",
        "kind",
        "scoop_force_max_N",
        "scoop_x_range_m",
        "scoop_cone_deg",
        "scoop_start_range_s",
        "scoop_duration_range_s",
    },
}


def _check_unknown(data: dict, source: str) -> None:
    for section, table in data.items():
        if section not in _KNOWN:
            raise InputError(f"{source}: unknown section [{section}]; expected {sorted(_KNOWN)}")
        if isinstance(table, dict):
            for key in table:
                if key not in _KNOWN[section]:
                    raise InputError(
                        f"{source}: unknown key [{section}] {key}; expected one of {sorted(_KNOWN[section])}"
                    )


def _check_flick(flick: Flick, board: Board, source: str) -> None:
    x, y, _ = flick.point_m
    if abs(x) > board.length_m / 2 or abs(y) > board.width_m / 2:
        in_mm = abs(x) * 1e-3 <= board.length_m / 2 and abs(y) * 1e-3 <= board.width_m / 2
        raise InputError(
            f"{_where(source, 'flick', 'point_m')} {list(flick.point_m)} is off the deck "
            f"(|x| <= {board.length_m / 2:.4f} m, |y| <= {board.width_m / 2:.4f} m)"
            + (": millimetres? divide by 1000" if in_mm else "")
        )
    if flick.force_N < 0:
        raise InputError(f"{_where(source, 'flick', 'force_N')} must be >= 0, got {flick.force_N}")
    if flick.start_s < 0:
        raise InputError(f"{_where(source, 'flick', 'start_s')} must be >= 0, got {flick.start_s}")
    if not flick.duration_s > 0:
        raise InputError(f"{_where(source, 'flick', 'duration_s')} must be positive, got {flick.duration_s}")


def _unit(v: tuple[float, float, float], what: str) -> tuple[float, float, float]:
    n = math.sqrt(sum(c * c for c in v))
    if n < 1e-12:
        raise InputError(f"{what} must not be the zero vector")
    return (v[0] / n, v[1] / n, v[2] / n)


def _axes(table: dict, source: str) -> tuple[str, str, str]:
    """``[sensor] axes``: three signed sensor axes naming each of x, y, z once."""
    if "axes" not in table:
        return ("x", "y", "z")
    value = table["axes"]
    where = _where(source, "sensor", "axes")
    if not isinstance(value, list) or len(value) != 3 or not all(isinstance(v, str) for v in value):
        raise InputError(f'{where} must be a list of three signed axes like ["-z", "x", "-y"], got {value!r}')
    names = [v.strip().lower() for v in value]
    if any(v not in AXIS_NAMES for v in names) or len({v[-1] for v in names}) != 3:
        raise InputError(f"{where} {value!r} must name each sensor axis x, y, z once, with an optional sign")
    return tuple(v.lstrip("+") for v in names)  # type: ignore[return-value]


def parse_experiment(data: dict, source: str = "<experiment>") -> Experiment:
    """Build a validated `Experiment` from a parsed TOML document."""
    _check_unknown(data, source)
    b = _section(data, "board", source, required=True)
    base: Board | None = None
    if "preset" in b:
        if b["preset"] not in PRESETS:
            raise InputError(f"{_where(source, 'board', 'preset')} must be one of {sorted(PRESETS)}")
        base = PRESETS[b["preset"]]
    inertia = None
    if "inertia_kgm2" in b:
        inertia = _vector(b, "board", "inertia_kgm2", source, 3, None)
    elif base is not None:
        inertia = base.inertia_kgm2
    dims = {
        key: _number(b, "board", key, source, getattr(base, key) if base else None)
        for key in ("length_m", "width_m", "mass_kg")
    }
    try:
        board = Board(**dims, inertia_kgm2=inertia)
    except InputError as exc:  # say which file
        raise InputError(f"{source}: {exc}") from None
    check_real_board(board, source)

    f = _section(data, "flick", source, required=False)
    defaults = Flick()
    flick = Flick(
        point_m=_vector(f, "flick", "point_m", source, 3, defaults.point_m),
        direction=_unit(
            _vector(f, "flick", "direction", source, 3, defaults.direction), f"{source}: [flick] direction"
        ),
        force_N=_number(f, "flick", "force_N", source, defaults.force_N),
        start_s=_number(f, "flick", "start_s", source, defaults.start_s),
        duration_s=_number(f, "flick", "duration_s", source, defaults.duration_s),
    )
    _check_flick(flick, board, source)

    s = _section(data, "sensor", source, required=False)
    sensor = Sensor(
        position_m=_vector(s, "sensor", "position_m", source, 3, (0.0, 0.0, 0.0)),
        gyro_range_dps=_number(s, "sensor", "gyro_range_dps", source, 2000.0),
        accel_range_g=_number(s, "sensor", "accel_range_g", source, 16.0),
        delay_ms=_number(s, "sensor", "delay_ms", source, 0.0),
        axes=_axes(s, source),
    )
    for key in ("gyro_range_dps", "accel_range_g"):
        if not getattr(sensor, key) > 0.0:
            raise InputError(f"{_where(source, 'sensor', key)} must be a positive full scale, got {s[key]!r}")
    if not 0.0 <= sensor.delay_ms <= 50.0:
        raise InputError(
            f"{_where(source, 'sensor', 'delay_ms')} must be between 0 and 50 ms "
            "(the MPU6050's low-pass filter delays 0.98-18.6 ms)"
        )

    r = _section(data, "rider", source, required=False)
    stance = r.get("stance", "regular")
    if stance not in STANCES:
        raise InputError(f'{_where(source, "rider", "stance")} must be "regular" or "goofy", got {stance!r}')

    i = _section(data, "initial", source, required=False)
    initial = Initial(
        roll_deg=_number(i, "initial", "roll_deg", source, 0.0),
        pitch_deg=_number(i, "initial", "pitch_deg", source, 0.0),
        yaw_deg=_number(i, "initial", "yaw_deg", source, 0.0),
    )
    if abs(initial.pitch_deg) >= 90.0:
        raise InputError(f"{_where(source, 'initial', 'pitch_deg')} must be within (-90, 90) deg")

    p = _section(data, "plan", source, required=False)
    pd = PLAN_PRESETS.get(b.get("preset"), PlanBounds())
    kind = p.get("kind")
    if kind is not None and not isinstance(kind, str):
        raise InputError(f"{_where(source, 'plan', 'kind')} must be a trick kind (text), got {kind!r}")
    if kind is not None and "target_roll_deg" in p:
        raise InputError(
            f"{source}: [plan] kind and target_roll_deg both set the target roll: give one of them"
        )
    plan = PlanBounds(
        force_max_N=_number(p, "plan", "force_max_N", source, pd.force_max_N),
        x_range_m=_vector(p, "plan", "x_range_m", source, 2, pd.x_range_m),
        y_range_m=_vector(p, "plan", "y_range_m", source, 2, pd.y_range_m),
        cone_deg=_number(p, "plan", "cone_deg", source, pd.cone_deg),
        target_time_s=_number(p, "plan", "target_time_s", source, pd.target_time_s),
        target_roll_deg=_number(p, "plan", "target_roll_deg", source, pd.target_roll_deg),
        kind=kind,
        scoop_force_max_N=_number(p, "plan", "scoop_force_max_N", source, pd.scoop_force_max_N),
        scoop_x_range_m=_vector(p, "plan", "scoop_x_range_m", source, 2, pd.scoop_x_range_m),
        scoop_cone_deg=_number(p, "plan", "scoop_cone_deg", source, pd.scoop_cone_deg),
        scoop_start_range_s=_vector(p, "plan", "scoop_start_range_s", source, 2, pd.scoop_start_range_s),
        scoop_duration_range_s=_vector(
            p, "plan", "scoop_duration_range_s", source, 2, pd.scoop_duration_range_s
        ),
    )
    if kind is not None:
        if kind not in PLAN_KINDS:
            where = _where(source, "plan", "kind")
            raise InputError(f"{where} {kind!r}: choose from {', '.join(PLAN_KINDS)}")
    if not plan.force_max_N > 0:
        raise InputError(f"{_where(source, 'plan', 'force_max_N')} must be positive")
    if not plan.scoop_force_max_N > 0:
        raise InputError(f"{_where(source, 'plan', 'scoop_force_max_N')} must be positive")
    for key, (lo, hi) in (
        ("scoop_start_range_s", plan.scoop_start_range_s),
        ("scoop_duration_range_s", plan.scoop_duration_range_s),
    ):
        if not 0.0 <= lo < hi or (key == "scoop_duration_range_s" and not lo > 0):
            raise InputError(
                f"{_where(source, 'plan', key)} must be [low, high] with 0 <= low < high "
                f"(a duration above 0), got {[lo, hi]}"
            )
    for key, (lo, hi), half in (
        ("x_range_m", plan.x_range_m, board.length_m / 2),
        ("y_range_m", plan.y_range_m, board.width_m / 2),
        ("scoop_x_range_m", plan.scoop_x_range_m, board.length_m / 2),
    ):
        if not lo < hi:
            raise InputError(
                f"{_where(source, 'plan', key)} must be [low, high] with low < high, got {[lo, hi]}"
            )
        if lo < -half or hi > half:
            raise InputError(
                f"{_where(source, 'plan', key)} {[lo, hi]} reaches off the deck (|.| <= {half:.4f} m)"
            )
    for key in ("cone_deg", "scoop_cone_deg"):
        if not 0.0 <= getattr(plan, key) <= 90.0:
            raise InputError(f"{_where(source, 'plan', key)} must be within [0, 90] deg")
    if not plan.target_time_s > flick.start_s:
        raise InputError(
            f"{_where(source, 'plan', 'target_time_s')} must be after the flick start ({flick.start_s} s)"
        )
    if plan.target_roll_deg == 0.0:
        raise InputError(
            f"{_where(source, 'plan', 'target_roll_deg')} must be non-zero (e.g. -360 for a kickflip)"
        )

    return Experiment(
        board=board,
        flick=flick,
        sensor=sensor,
        initial=initial,
        plan=plan,
        source=source,
        flick_keys=frozenset(k for k in ("force_N", "start_s", "duration_s") if k in f),
        board_preset=b["preset"] if base is not None and any(k not in b for k in dims) else None,
        rider=Rider(stance=stance),
        sensor_keys=frozenset(s),
    )


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment file; errors are `InputError`."""
    path = Path(path)
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such experiment file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: invalid TOML ({exc})") from None
    return parse_experiment(data, source=str(path))


def default_experiment() -> Experiment:
    """The seed paper's pre-experiment: paper board, 5 N at [0.0895, 0.0425, 0] m."""
    return Experiment(board=PRESETS["paper"], source="<paper defaults>")


def meta_path_for(recording: str | Path) -> Path:
    """The default experiment file beside a recording: ``flip.csv`` -> ``flip.toml``."""
    return Path(recording).with_suffix(".toml")

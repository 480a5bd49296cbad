"""The checks every config's ``validate()`` uses, the one scalar-arithmetic guard, one formatter.

Each check raises ``ValueError`` whose message starts with the field's name as the caller passes it
(e.g. ``"position.latency must be >= 0, got -0.1"``), so a scenario error names its YAML key.
"""

import contextlib
import contextvars
import copy
import math
import numbers
import os
import reprlib
import stat
import tempfile

import numpy as np


#: The sane ranges every config's ``validate()`` uses (documented in docs/scenarios.md): a
#: sample or event period, s (below 0.1 ms a Python block cannot keep up: 1e-300
#: never finishes); a time (event times, durations), s; a gain of a control or estimation law;
#: a natural frequency or rate, rad/s or 1/s.
MIN_PERIOD = 1e-4
MAX_PERIOD = 1e3
MAX_TIME = 1e5
MAX_GAIN = 1e6
MAX_FREQUENCY = 1e3
#: A sliding-mode switching gain rho (m/s^2 or rad/s^2): the paper's is 1.5; far above, the
#: integrator's step collapses and a run makes no progress (1e9: none in minutes).
MAX_SWITCHING_GAIN = 1e4
#: A force or moment, N or N m (a stuck thruster's thrust): the generalized force beyond which a
#: run is declared diverged (``auv_drake.simulation.run.DivergenceLimits.max_force``).
MAX_FORCE = 1e6
#: A speed (current, sensor bias and noise), m/s; an angle (a direction), rad.
MAX_SPEED = 1e2
MAX_ANGLE = 1e4
#: Rows of an estimator's measurement history (history_length / prediction_period): 1e5 rows
#: already cost megabytes per state; 1e7 took minutes to build, 1e9 ran out of memory.
MAX_HISTORY_ROWS = 100_000
#: Floats in a row of that many (the 6-state EKF's history row: 1 + 6 + 36 + 4).
HISTORY_ROW_FLOATS = 47
#: A noise standard deviation or density, or an initial standard deviation, of an estimator's
#: model (SI units): below MIN_NOISE its inverse overflows, above MAX_NOISE its square does.
MIN_NOISE = 1e-9
MAX_NOISE = 1e6
#: Seeds are 32-bit words (numpy's SeedSequence takes more, the results tables do not).
MAX_SEED = 2**32 - 1
#: Longest excerpt of a value an error message prints, characters.
EXCERPT_CHARACTERS = 200

_excerpt_repr = reprlib.Repr()
_excerpt_repr.maxlist = _excerpt_repr.maxtuple = _excerpt_repr.maxdict = 12
_excerpt_repr.maxarray = 12
_excerpt_repr.maxlevel = 4
_excerpt_repr.maxstring = _excerpt_repr.maxother = EXCERPT_CHARACTERS


def excerpt(value, limit: int = EXCERPT_CHARACTERS) -> str:
    """``repr(value)`` cut to at most ``limit`` characters, without building the whole repr of a
    large value (lists, dicts and strings are abbreviated with "...")."""
    if isinstance(value, np.ndarray):
        value = value.ravel()[:13].tolist() if value.size > 12 else value.tolist()
    text = _excerpt_repr.repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def listed(names, most: int = 5) -> str:
    """The first ``most`` of ``names`` joined by commas, with how many more there are."""
    names = list(names)
    more = f" and {len(names) - most} more" if len(names) > most else ""
    return ", ".join(names[:most]) + more


def is_finite_number(value) -> bool:
    """A real number (not a bool) that is finite."""
    return (isinstance(value, numbers.Real) and not isinstance(value, bool)
            and math.isfinite(value))


def check_number(name: str, value, minimum=None, strict: bool = False, maximum=None,
                 strict_maximum: bool = False, *, reason: str = None,
                 allow_infinity: bool = False, floor=None, ceiling=None) -> float:
    """``value`` as a float, after checking it is a finite real within the bounds given.

    ``minimum``/``maximum``: inclusive bounds, exclusive where ``strict``/``strict_maximum``
    (with both, the message gives the interval: "must be in [0, 1]").
    ``reason``: why the bound holds, put in parentheses after it in the message.
    ``allow_infinity``: accept +-inf (an end time that never comes); NaN is still refused.
    ``floor``/``ceiling``: the ends of the field's sane range (MIN_PERIOD, MAX_GAIN, ...),
    inclusive, checked after the bounds that define the field (so 0 for a period is still "must
    be > 0"; 1e-300 is "must be >= 0.0001"; 1e308 for a gain "must be <= 1e+06").
    """
    if allow_infinity:
        if not (isinstance(value, numbers.Real) and not isinstance(value, bool)
                and not math.isnan(value)):
            raise ValueError(f"{name} must be a number (or .inf), got {excerpt(value)}")
    elif not is_finite_number(value):
        raise ValueError(f"{name} must be a finite number, got {excerpt(value)}")
    why = f" ({reason})" if reason else ""
    below = minimum is not None and not (value > minimum if strict else value >= minimum)
    above = maximum is not None and not (value < maximum if strict_maximum else value <= maximum)
    if (below or above) and minimum is not None and maximum is not None:
        interval = f"{'(' if strict else '['}{minimum}, {maximum}{')' if strict_maximum else ']'}"
        raise ValueError(f"{name} must be in {interval}{why}, got {excerpt(value)}")
    if below:
        raise ValueError(f"{name} must be {'>' if strict else '>='} {minimum}{why}, "
                         f"got {excerpt(value)}")
    if above:
        raise ValueError(f"{name} must be {'<' if strict_maximum else '<='} {maximum}{why}, "
                         f"got {excerpt(value)}")
    if floor is not None and value < floor:
        raise ValueError(f"{name} must be >= {floor:g}{why}, got {excerpt(value)}")
    if ceiling is not None and value > ceiling:
        raise ValueError(f"{name} must be <= {ceiling:g}{why}, got {excerpt(value)}")
    return float(value)


def check_integer(name: str, value, minimum=None, maximum=None) -> int:
    """``value`` as an int, after checking it is an integer (not a bool) within the bounds."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {excerpt(value)}")
    if minimum is not None and maximum is not None and not minimum <= value <= maximum:
        raise ValueError(f"{name} must be in {minimum}..{maximum}, got {excerpt(value)}")
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {excerpt(value)}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {excerpt(value)}")
    return int(value)


def check_vector(name: str, values, length: int, labels=None, **bounds) -> np.ndarray:
    """``values`` as a float array of ``length`` entries, each checked by :func:`check_number`
    with ``bounds`` (its keyword arguments: ``minimum``, ``strict``, ``maximum``, ...); ``labels``
    names the entries in the length error (e.g. "x, y, psi")."""
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__") or \
            len(values) != length:
        what = f" ({labels})" if labels else ""
        raise ValueError(f"{name} must have {length} entries{what}, got {excerpt(values)}")
    return np.array([check_number(f"{name}[{index}]", value, **bounds)
                     for index, value in enumerate(values)], dtype=float)


def check_array(name: str, values, shape=None) -> np.ndarray:
    """``values`` as a float array, every entry finite, of ``shape`` if given ("must have 3
    entries" for a vector, "must be 6x6" for a matrix)."""
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {excerpt(values)}") from None
    if shape is not None and array.shape != tuple(shape):
        what = (f"have {shape[0]} entries" if len(shape) == 1
                else "be " + "x".join(str(size) for size in shape))
        raise ValueError(f"{name} must {what}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {excerpt(values)}")
    return array


def check_bool(name: str, value) -> bool:
    """Raise unless ``value`` is a bool (YAML ``true``/``false``)."""
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be true or false, got {excerpt(value)}")
    return value


def check_choice(name: str, value, choices) -> None:
    """Raise unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {tuple(choices)}, got {excerpt(value)}")


#: True while a scenario plan's builder makes its blocks (``trusted_configs``).
_TRUSTED = contextvars.ContextVar("trusted_configs", default=False)


@contextlib.contextmanager
def trusted_configs():
    """Within: the blocks' constructors do not validate their configs (``check_config``,
    ``validated_copy``). Only the builder of a validated scenario plan
    (``auv_drake.simulation.plan``) enters it; a block built elsewhere validates its configs."""
    token = _TRUSTED.set(True)
    try:
        yield
    finally:
        _TRUSTED.reset(token)


def untrusted(function):
    """``function`` called outside ``trusted_configs`` (a caller's code run by a plan's builder,
    such as a block replacement, whose blocks validate their configs)."""
    def call(*args, **kwargs):
        token = _TRUSTED.set(False)
        try:
            return function(*args, **kwargs)
        finally:
            _TRUSTED.reset(token)
    return call


def check_config(config, *args, **kwargs) -> None:
    """``config.validate(*args, **kwargs)``, skipped within ``trusted_configs`` (a plan's
    builder, whose configs the plan validated)."""
    if not _TRUSTED.get():
        config.validate(*args, **kwargs)


def validated_copy(config, default):
    """A block's private copy of ``config`` (``default()`` when None), validated (unless within
    ``trusted_configs``): later edits of the caller's object cannot change a built block."""
    config = default() if config is None else config
    check_config(config)
    return copy.deepcopy(config)


def scalar_arithmetic_guard(T):
    """Context for numpy arithmetic on object arrays of AutoDiffXd or Expression.

    Drake fills fresh Expression values with a NaN-boxed payload, and numpy does not clear the
    floating-point status before an object-array loop, so a stale "invalid" flag surfaces as a
    spurious RuntimeWarning (drake#17898, #18757). Arithmetic on Drake scalars cannot set the flag
    itself, so only that warning is silenced, and only for non-float scalars.
    """
    return contextlib.nullcontext() if T is float else np.errstate(invalid="ignore")


def format_complex(value: complex, spec: str = ".4g", separator: str = "") -> str:
    """``a`` for a real value, ``a+bj`` otherwise (``a{separator}+bj``), each part formatted with
    ``spec``, the imaginary part always signed (eigenvalues in reports and error messages)."""
    value = complex(value)
    if abs(value.imag) < 1e-12:
        return f"{value.real:{spec}}"
    imaginary_spec = spec if spec.startswith("+") else "+" + spec
    return f"{value.real:{spec}}{separator}{value.imag:{imaginary_spec}}j"


def check_history_rows(name: str, history_length: float, prediction_period: float,
                       row_size: int = HISTORY_ROW_FLOATS) -> None:
    """An estimator's history of ``history_length / prediction_period`` rows of ``row_size``
    floats holds at most MAX_HISTORY_ROWS rows of HISTORY_ROW_FLOATS (the 6-state EKF's row):
    ValueError naming ``name``'s two fields otherwise."""
    rows = history_length / prediction_period
    limit = MAX_HISTORY_ROWS * HISTORY_ROW_FLOATS // max(int(row_size), 1)
    if rows > limit:
        raise ValueError(
            f"{name}.history_length / prediction_period must be <= {limit} rows of history "
            f"({row_size} floats each), got {history_length:g} s / {prediction_period:g} s = "
            f"{rows:.3g}")


_SPECIAL_FILE_KINDS = (
    (stat.S_ISFIFO, "a FIFO (named pipe)", " (reading it would wait for a writer)"),
    (stat.S_ISCHR, "a character device", " (a device such as /dev/zero never ends)"),
    (stat.S_ISBLK, "a block device", ""), (stat.S_ISSOCK, "a socket", ""))


def check_not_special_file(label: str, path) -> None:
    """Raise ValueError starting with ``label`` when ``path`` exists (after links) and is neither
    a regular file nor a folder: a FIFO, a device (``/dev/zero`` never ends) or a socket, which a
    config or log cannot be. Checked with ``os.stat`` before anything opens it; a missing path or
    a folder is left to the caller's own message."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return
    for is_kind, kind, why in _SPECIAL_FILE_KINDS:
        if is_kind(mode):
            raise ValueError(f"{label}: is {kind}, not a regular file{why}")
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        raise ValueError(f"{label}: is not a regular file")


def check_writable_folder(label: str, folder: str) -> str:
    """Create ``folder`` if needed and check that a file can be written into it (one is created
    and removed: a permission bit is not enough, root ignores them). Raises ValueError starting
    with ``label`` ("--out runs/x", "run folder 'runs/x'") when it is a file or cannot be
    written. Returns ``folder``."""
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise ValueError(f"{label}: is a file, not a folder")
    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        raise ValueError(f"{label}: cannot be written ({error.strerror or error})") from None
    return folder

"""Fault specs: what to break on the bus or in a process, when, where, and how often.

One frozen dataclass per fault kind, loaded from a scenario's ``faults:`` list (a
``variant_list(FAULT_KINDS)``) or parsed from the command line by ``parse_fault``
(``--fault drop:ids=0x181+0x182,probability=0.01``). The injection itself is in
``hil.bus.faults`` (the bus wrapper), ``hil.bus.babble`` and ``hil.bus.process_faults``;
``docs/faults.md`` describes every kind.

Frame faults select frames by CAN ID (``ids``, empty: all), by ``direction`` (``rx``: frames
the node receives, ``tx``: frames it sends, ``both``), by ``node`` (``drive``, ``controller``,
``both``) and by a window [``start_s``, ``end_s``) of the run's time (``end_s`` None: to the
end of the run). Random decisions come from ``seed``: the same scenario gives the same faults.

Every time of a fault is the run's: t = k * period_s of the master's SYNC k since time zero
(``hil.bus.run_clock``), so that a window closes and a process fault fires in lockstep as in
real time; ``fault_text`` writes a spec back as its ``--fault`` argument.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass

from controller.params import rule
from hil.config.loader import load_dataclass
from hil.errors import ConfigError

DIRECTIONS = ("rx", "tx", "both")
NODES = ("drive", "controller", "both")
PROCESSES = ("drive", "controller", "logger")
MAX_STANDARD_ID = 0x7FF
MAX_EXTENDED_ID = 0x1FFFFFFF

# A corrupted frame is lost and sent again: an error frame, then the frame once more. At
# 1 Mbit/s one bit lasts 1 us. Error frame: a 6-bit error flag, up to 6 more bits where the
# other nodes' flags follow it, an 8-bit delimiter and the 3-bit intermission = 23 bits.
# The frame again: 11-bit ID, 8 data bytes, 111 bits plus at most 24 stuff bits = 135 bits.
ERROR_FRAME_BITS = 6 + 6 + 8 + 3
FRAME_BITS = 111 + 24
BITRATE_BPS = 1_000_000
RETRANSMISSION_S = (ERROR_FRAME_BITS + FRAME_BITS) / BITRATE_BPS  # 158 us
# A burst longer than this (about a minute of frames at 1 kHz) is a silence: use ``silence``.
MAX_BURST = 65_535
MAX_SEED = 2**63 - 1  # random.Random takes any integer; bounded so a seed stays a number


def _window_problems(start_s: float, end_s: float | None) -> list[str]:
    if end_s is not None and not end_s > start_s:
        return [f"end_s (={end_s}) must be > start_s (={start_s})"]
    return []


def _seed_problems(seed: int) -> list[str]:
    return [] if abs(seed) <= MAX_SEED else [f"seed (={seed}) must be within +-{MAX_SEED}"]


def _probability_problems(p: float) -> list[str]:
    return [] if p <= 1.0 else [f"probability (={p}) must be <= 1"]


@dataclass(frozen=True)
class FrameFault:
    """What every frame fault selects: IDs, direction, node and a window of the run's time."""

    ids: tuple[int, ...] = ()  # empty: every ID
    direction: str = rule("in", DIRECTIONS, default="rx")
    node: str = rule("in", NODES, default="both")
    start_s: float = rule(">=", 0, default=0.0)
    end_s: float | None = None  # None: to the end of the run
    seed: int = 0

    def check(self) -> list[str]:
        bad = [i for i in self.ids if not 0 <= i <= MAX_STANDARD_ID]
        problems = [f"ids (={', '.join(hex(i) for i in bad)}) must be standard 11-bit IDs "
                    f"(0x000 to 0x{MAX_STANDARD_ID:03x})"] if bad else []
        return problems + _window_problems(self.start_s, self.end_s) + _seed_problems(self.seed)

    def applies_to(self, node: str, direction: str) -> bool:
        return self.node in (node, "both") and self.direction in (direction, "both")


@dataclass(frozen=True)
class Drop(FrameFault):
    """Each selected frame is lost with ``probability``; then the next ``burst`` - 1 too."""

    probability: float = rule(">=", 0, default=1.0)
    burst: int = rule(">=", 1, default=1)

    def check(self) -> list[str]:
        too_long = [f"burst (={self.burst}) must be <= {MAX_BURST}; a longer loss is a "
                    "silence"] if self.burst > MAX_BURST else []
        return super().check() + _probability_problems(self.probability) + too_long


@dataclass(frozen=True)
class Delay(FrameFault):
    """Each selected frame arrives ``delay_s`` + uniform(0, ``jitter_s``) later. Frames behind
    it pass it, unless ``keep_order``: then no selected frame overtakes an earlier one."""

    delay_s: float = rule(">=", 0, default=0.0)
    jitter_s: float = rule(">=", 0, default=0.0)
    keep_order: bool = False

    def check(self) -> list[str]:
        zero = ["delay_s or jitter_s must be > 0"] if self.delay_s + self.jitter_s <= 0 else []
        return super().check() + zero


@dataclass(frozen=True)
class Duplicate(FrameFault):
    """Each selected frame arrives twice with ``probability``."""

    probability: float = rule(">=", 0, default=1.0)

    def check(self) -> list[str]:
        return super().check() + _probability_problems(self.probability)


@dataclass(frozen=True)
class Reorder(FrameFault):
    """Each selected frame is held, with ``probability``, and delivered after the next frame
    that passes in the same direction."""

    probability: float = rule(">=", 0, default=1.0)

    def check(self) -> list[str]:
        return super().check() + _probability_problems(self.probability)


@dataclass(frozen=True)
class Corrupt(FrameFault):
    """Each selected frame is corrupted with ``probability``: an error frame, and the frame
    arrives again ``retransmission_s`` later (default ``RETRANSMISSION_S``, 158 us)."""

    probability: float = rule(">=", 0, default=1.0)
    retransmission_s: float = rule(">", 0, default=RETRANSMISSION_S)

    def check(self) -> list[str]:
        return super().check() + _probability_problems(self.probability)


@dataclass(frozen=True)
class Silence(FrameFault):
    """Nothing selected passes during the window (by default: every frame, both ways)."""

    direction: str = rule("in", DIRECTIONS, default="both")


@dataclass(frozen=True)
class Babble:
    """A babbling node: frames at ``id``, ``rate_hz``, ``dlc`` bytes of ``data`` (None: random
    bytes from ``seed``), during [``start_s``, ``end_s``) of the run's time. ``extended``: a
    29-bit ID; ``remote``: remote frames (a request for ``dlc`` bytes, no data)."""

    id: int = rule(">=", 0, default=0x000)  # 0x000: wins every arbitration on real CAN
    rate_hz: float = rule(">", 0, default=1000.0)
    dlc: int = rule("in", tuple(range(9)), default=8)
    data: tuple[int, ...] | None = None
    start_s: float = rule(">=", 0, default=0.0)
    end_s: float | None = None
    seed: int = 0
    extended: bool = False
    remote: bool = False

    def check(self) -> list[str]:
        limit = MAX_EXTENDED_ID if self.extended else MAX_STANDARD_ID
        problems = [] if self.id <= limit else [
            f"id (={hex(self.id)}) must be {'a 29' if self.extended else 'an 11'}-bit ID "
            f"(<= 0x{limit:03x})" + ("" if self.extended else "; extended: true for more")]
        if self.remote and self.data is not None:
            problems.append("data must not be given for remote frames (they carry none)")
        if self.data is not None:
            if len(self.data) != self.dlc:
                problems.append(f"data ({len(self.data)} bytes) must have dlc "
                                f"(={self.dlc}) bytes")
            if any(not 0 <= b <= 255 for b in self.data):
                problems.append(f"data (={list(self.data)}) must be bytes (0 to 255)")
        return (problems + _window_problems(self.start_s, self.end_s)
                + _seed_problems(self.seed))


@dataclass(frozen=True)
class Kill:
    """SIGKILL to ``process`` at ``at_s`` of the run's time (the first cycle at or after it)."""

    process: str = rule("in", PROCESSES, default="controller")
    at_s: float = rule(">=", 0, default=1.0)


@dataclass(frozen=True)
class Pause:
    """SIGSTOP to ``process`` at ``at_s`` (run's time), SIGCONT ``duration_s`` of wall time
    later (a stopped controller stops the run's clock in lockstep: a stall is wall time)."""

    process: str = rule("in", PROCESSES, default="controller")
    at_s: float = rule(">=", 0, default=1.0)
    duration_s: float = rule(">", 0, default=0.1)


FAULT_KINDS: dict[str, type] = {
    "drop": Drop, "delay": Delay, "duplicate": Duplicate, "reorder": Reorder,
    "corrupt": Corrupt, "silence": Silence, "babble": Babble, "kill": Kill, "pause": Pause,
}
FRAME_FAULTS = (Drop, Delay, Duplicate, Reorder, Corrupt, Silence)
HOLDING_FAULTS = (Drop, Delay, Reorder, Corrupt, Silence)  # a frame comes late or never
PROCESS_FAULTS = (Kill, Pause)


def kind_name(spec: object) -> str:
    """The ``kind`` under which ``spec``'s class is registered in ``FAULT_KINDS``."""
    return next(k for k, c in FAULT_KINDS.items() if type(spec) is c)


# -- the command line: KIND:key=value,key=value ------------------------------------------

_TRUE, _FALSE = ("true", "yes", "1", "on"), ("false", "no", "0", "off")


def _value(text: str, tp: typing.Any) -> typing.Any:
    """``text`` as YAML would have given it for a field of type ``tp`` (raises ValueError)."""
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    if type(None) in typing.get_args(tp):
        if text.lower() in ("none", "null", ""):
            return None
        tp = args[0]
    if typing.get_origin(tp) is tuple:
        return [_value(part, typing.get_args(tp)[0]) for part in text.split("+") if part]
    if tp is int:
        return int(text, 0)
    if tp is float:
        return float(text)
    if tp is bool:
        if text.lower() in _TRUE + _FALSE:
            return text.lower() in _TRUE
        raise ValueError(f"{text!r} is not true or false")
    return text


def parse_fault(text: str) -> object:
    """One ``--fault`` argument, ``KIND:key=value,key=value``, as a fault spec.

    IDs and other integers are hex (``0x181``) or decimal; lists join items with ``+``
    (``ids=0x181+0x182``). Raises ``ConfigError`` naming the bad key and the allowed ones.
    """
    source = f"--fault {text!r}"
    kind, _, rest = text.partition(":")
    kind = kind.strip()
    if kind not in FAULT_KINDS:
        raise ConfigError(source, [f"unknown fault kind {kind!r} (expected one of: "
                                   f"{', '.join(FAULT_KINDS)})"])
    cls = FAULT_KINDS[kind]
    hints = typing.get_type_hints(cls)
    keys = [f.name for f in dataclasses.fields(cls)]
    data, problems = {}, []
    for item in filter(None, (part.strip() for part in rest.split(","))):
        key, eq, value = (s.strip() for s in item.partition("="))
        if key not in keys:
            problems.append(f"unknown key {key!r} (expected one of: {', '.join(keys)})")
        elif not eq:
            problems.append(f"{key!r} needs a value ({key}=...)")
        elif key in data:
            problems.append(f"{key} given twice")
        else:
            try:
                data[key] = _value(value, hints[key])
            except ValueError:
                problems.append(f"{key} (={value!r}) must be "
                                f"{_expected(hints[key])}")
    if problems:
        raise ConfigError(source, problems)
    return load_dataclass(cls, data, source)


def fault_text(spec: object) -> str:
    """``spec`` as its ``--fault`` argument (``parse_fault`` reads it back): its kind and the
    keys that differ from their defaults, e.g. ``drop:ids=0x080,node=drive,start_s=1``."""
    parts = []
    for f in dataclasses.fields(spec):
        value = getattr(spec, f.name)
        if f.default is not dataclasses.MISSING and value == f.default:
            continue
        if isinstance(value, bool) or value is None:
            text = str(value).lower()
        elif isinstance(value, tuple):
            text = "+".join(f"0x{v:03x}" if f.name == "ids" else f"0x{v:02x}" for v in value)
        elif f.name == "id":
            text = f"0x{value:03x}"
        else:
            text = f"{value:g}" if isinstance(value, float) else str(value)
        parts.append(f"{f.name}={text}")
    kind = kind_name(spec)
    return f"{kind}:{','.join(parts)}" if parts else kind


def _expected(tp: typing.Any) -> str:
    text = str(tp).replace("typing.", "")
    if "tuple[int" in text:
        return "integers joined by + (hex 0x.. or decimal)"
    if "int" in text:
        return "an integer (hex 0x.. or decimal)"
    if "float" in text:
        return "a number"
    if "bool" in text:
        return "true or false"
    return f"a {text}"

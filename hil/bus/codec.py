"""The hot-path frame codec, compiled once from the DBC (configs/crane.dbc).

The DBC is the single source of truth: ``FrameCodec.from_dbc`` reads it with cantools once,
derives each message's layout from the signal definitions (start bit, length, signedness,
factor, offset, byte order) and generates one small Python encoder and decoder per message.
A message whose signals all sit on byte boundaries with 8/16/32/64-bit lengths gets a
``struct`` format (``<HiB``, padding as ``x``); any other gets integer bit packing
(``int.from_bytes(data, "little")`` with a shift, a mask and a sign extension per signal).
No byte offset is typed by hand anywhere, and the codec knows nothing about buses.

Conversions, identical to cantools and to ``hil.plant.effects.quantise`` (a lockstep HIL run
reproduces MIL bit for bit):
- physical -> raw: ``round((value - offset) / factor)`` (``round(value / factor)`` when the
  offset is 0, Python's round half to even);
- raw -> physical: ``raw * factor + offset``; a signal whose factor and offset are integers
  decodes to ``int``, any other to ``float``.

Strict by default: a value whose raw value falls outside the signal's raw range (the type's
range, narrowed by the DBC minimum/maximum when those are tighter) raises ``FrameError``
naming the message, the signal, the allowed physical range and the value. So a value is
accepted up to half a resolution step beyond the range ends, because it encodes to the end
value. NaN and infinities always raise. Saturation clamps to the raw range instead: per call
(``m.encode(*values, saturate=True)``, ``codec.encode(name, values, saturate=True)``) or per
message encoder (``codec.message(name, saturate=True)`` or ``saturate={"force_actual"}``).

Supported: little-endian (Intel) integer signals, no multiplexing; a DBC with big-endian,
float or multiplexed signals raises ``FrameError`` at load time, naming the message and
signal. Value tables (VAL_) are ignored: such signals decode to numbers.

The 8-byte DRIVE_TPDO1 is full: a CiA 402 statusword (16 bit) and an int32 position leave
16 bits, split into a 12-bit force readback (0.25 N, -512..511.75 N, above the 200 N force
limit) and the SYNC counter mod 16 (4 bit), so a TPDO 16 or more cycles late cannot be told
from a current one by its counter. The DBC's CM_ comments say the same.
"""

from __future__ import annotations

import keyword
import struct
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

from hil.bus.layout import MessageLayout, SignalLayout, message_layout
from hil.errors import FrameError
from hil.paths import DBC

DEFAULT_DBC = DBC


# --- code generation ---------------------------------------------------------------------

def _param_names(layout: MessageLayout) -> list[str]:
    """Signal names as parameters (clear TypeErrors), ``_sN`` where a name cannot be one."""
    return [s.name if s.name.isidentifier() and not keyword.iskeyword(s.name)
            and not s.name.startswith("_") and s.name != "saturate" else f"_s{i}"
            for i, s in enumerate(layout.signals)]


def _encoder_source(layout: MessageLayout, saturate: frozenset[str], name: str,
                    per_call: bool, bound: tuple[tuple[str, ...], tuple[str, ...]] | None = None
                    ) -> str:
    """``def name(*values)``; with ``per_call`` a keyword ``saturate=False`` that, when true,
    hands the call to ``_saturate_all`` (the encoder that clamps every signal). ``bound``:
    (parameters, one expression over them per signal) instead of a value per signal
    (``MessageCodec.bound_encoder``)."""
    if bound is None:
        params = _param_names(layout)
        args = ", ".join(params)
        failed = f"_not_encodable(({args},), _e)"
    else:
        args = ", ".join(bound[0])
        params = [f"_v{i}" for i in range(len(layout.signals))]
        failed = "_not_encodable_bound(locals(), _e)"
    head = [f"def {name}({args}, *, saturate=False):",
            f"    if saturate: return _saturate_all({args})"] if per_call else \
           [f"def {name}({args}):"]
    body = [] if bound is None else [f"        _v{i} = {expr}" for i, expr in enumerate(bound[1])]
    for i, (s, p) in enumerate(zip(layout.signals, params)):
        if s.offset:
            scaled = f"({p} - {s.offset!r}) / {s.factor!r}"
        elif s.factor != 1:
            scaled = f"{p} / {s.factor!r}"
        else:
            scaled = p
        body.append(f"        _r{i} = round({scaled})")
        if s.name in saturate:
            body.append(f"        if _r{i} < {s.raw_min}: _r{i} = {s.raw_min}")
            body.append(f"        elif _r{i} > {s.raw_max}: _r{i} = {s.raw_max}")
        else:
            body.append(f"        if not {s.raw_min} <= _r{i} <= {s.raw_max}: "
                        f"raise _out_of_range({i}, {p})")
    fmt = layout.struct_format
    if fmt is not None:
        pack = f"_pack({', '.join(f'_r{i}' for i in layout.packing_order)})"
    else:
        fields = []
        for i, s in enumerate(layout.signals):
            raw = f"(_r{i} & {s.mask:#x})" if s.signed else f"_r{i}"
            fields.append(f"{raw} << {s.start_bit}" if s.start_bit else raw)
        pack = f"({' | '.join(f'({f})' for f in fields)}).to_bytes({layout.dlc}, 'little')"
    return "\n".join([
        *head,
        "    try:",
        *body,
        "    except (TypeError, ValueError, OverflowError) as _e:",
        f"        raise {failed} from _e",
        f"    return {pack}",
    ])


def _physical(s: SignalLayout, raw: str) -> str:
    if s.decodes_to_int and s.factor == 1 and s.offset == 0:
        return raw
    scaled = f"{raw} * {s.factor!r}"
    return f"{scaled} + {s.offset!r}" if s.offset else scaled


def _decoder_source(layout: MessageLayout) -> str:
    head = ["def decode(data):",
            f"    if len(data) != {layout.dlc}: raise _bad_length(data)"]
    n = len(layout.signals)
    if layout.struct_format is not None:
        order = layout.packing_order
        if order == tuple(range(n)) and all(_physical(s, "x") == "x" for s in layout.signals):
            return "\n".join([*head, "    return _unpack(data)"])
        fields = ", ".join(f"_a{i}" for i in order)
        values = [_physical(s, f"_a{i}") for i, s in enumerate(layout.signals)]
        return "\n".join([*head, f"    {fields}, = _unpack(data)",
                          f"    return ({', '.join(values)},)"])
    values = []
    for s in layout.signals:
        raw = f"(_r >> {s.start_bit})" if s.start_bit else "_r"
        if s.start_bit + s.length_bits < 8 * layout.dlc:
            raw = f"({raw} & {s.mask:#x})"
        if s.signed:
            sign = 1 << (s.length_bits - 1)
            raw = f"(({raw} ^ {sign:#x}) - {sign:#x})"
        values.append(_physical(s, raw))
    return "\n".join([*head, "    _r = _from_bytes(data, 'little')",
                      f"    return ({', '.join(values)},)"])


def _compile(source: str, name: str, namespace: dict) -> Callable:
    code = compile(source, f"<hil.bus.codec {namespace['_message']}>", "exec")
    exec(code, namespace)
    return namespace[name]


class MessageCodec:
    """The compiled encoder/decoder of one message; values are positional, signal order.

    ``encode(*values, saturate=False) -> bytes`` takes physical values (m, N, rad, ...);
    ``saturate=True`` clamps every signal for this call, on top of the signals this codec
    clamps anyway (``saturated``). ``decode(data) -> tuple`` gives the values back. Both are
    plain generated functions (no method binding, no loop over signals).
    """

    __slots__ = ("layout", "name", "frame_id", "dlc", "signal_names", "units", "saturated",
                 "encode", "decode", "encoder_source", "decoder_source", "_namespace")

    def __init__(self, layout: MessageLayout, saturate: frozenset[str] = frozenset()):
        self.layout = layout
        self.name = layout.name
        self.frame_id = layout.frame_id
        self.dlc = layout.dlc
        self.signal_names = tuple(s.name for s in layout.signals)
        self.units = tuple(s.unit for s in layout.signals)
        self.saturated = saturate
        fmt = layout.struct_format
        packer = struct.Struct(fmt) if fmt is not None else None
        namespace = {
            "_message": layout.name,
            "_out_of_range": self._out_of_range,
            "_not_encodable": self._not_encodable,
            "_bad_length": self._bad_length,
            "_from_bytes": int.from_bytes,
            "_pack": packer.pack if packer else None,
            "_unpack": packer.unpack if packer else None,
            "_not_encodable_bound": self._not_encodable_bound,
        }
        self._namespace = namespace
        everything = frozenset(self.signal_names)
        _compile(_encoder_source(layout, everything, "_saturate_all", per_call=False),
                 "_saturate_all", namespace)
        self.encoder_source = _encoder_source(layout, saturate, "encode", per_call=True)
        self.decoder_source = _decoder_source(layout)
        self.encode: Callable[..., bytes] = _compile(self.encoder_source, "encode", namespace)
        self.decode: Callable[[bytes], tuple] = _compile(self.decoder_source, "decode",
                                                         namespace)

    def bound_encoder(self, params: tuple[str, ...], values: tuple[str, ...],
                      constants: Mapping[str, object] | None = None) -> Callable[..., bytes]:
        """An encoder of ``params`` whose signal values (physical, signal order) are the Python
        expressions ``values`` over them and ``constants``: a caller that converts its own
        quantities into the signals' units (``hil.control.link``: newtons into per mille)
        has the conversion compiled into the encoder, one call a frame instead of two.
        Checked as ``encode`` is (``FrameError`` naming the signal and its value)."""
        if len(values) != len(self.signal_names):
            raise FrameError(f"{self.name}: {len(values)} values for "
                             f"{len(self.signal_names)} signals", message_name=self.name)
        namespace = {**self._namespace, **(constants or {})}
        source = _encoder_source(self.layout, self.saturated, "bound", per_call=False,
                                 bound=(tuple(params), tuple(values)))
        return _compile(source, "bound", namespace)

    def __repr__(self) -> str:
        sat = f", saturate={sorted(self.saturated)}" if self.saturated else ""
        return f"MessageCodec({self.name}, 0x{self.frame_id:03X}, {self.dlc} bytes{sat})"

    def encode_values(self, values: Mapping[str, float]) -> bytes:
        """Encode from a ``{signal: physical value}`` mapping holding exactly the signals."""
        missing = [n for n in self.signal_names if n not in values]
        unknown = [n for n in values if n not in self.signal_names]
        if missing or unknown:
            parts = ([f"missing {', '.join(missing)}"] if missing else []) + \
                    ([f"unknown {', '.join(map(str, unknown))}"] if unknown else [])
            raise FrameError(f"{self.name}: {'; '.join(parts)} (signals: "
                             f"{', '.join(self.signal_names)})", message_name=self.name)
        return self.encode(*(values[n] for n in self.signal_names))

    def decode_values(self, data: bytes) -> dict[str, int | float]:
        return dict(zip(self.signal_names, self.decode(data)))

    # --- errors (off the hot path) ---

    def _where(self, i: int) -> tuple[SignalLayout, str]:
        s = self.layout.signals[i]
        return s, f"{self.name}.{s.name}"

    def _value_text(self, s: SignalLayout, value: object) -> str:
        return f"{value!r} {s.unit}" if s.unit else repr(value)

    def _out_of_range(self, i: int, value: object) -> FrameError:
        s, where = self._where(i)
        allowed = s.range_text()
        return FrameError(f"{where}: {self._value_text(s, value)} is outside {allowed}",
                          message_name=self.name, signal_name=s.name, value=value,
                          allowed=allowed)

    def _not_encodable(self, values: tuple, exc: Exception) -> FrameError:
        for i, (s, v) in enumerate(zip(self.layout.signals, values)):
            try:
                round((v - s.offset) / s.factor)
            except (TypeError, ValueError, OverflowError):
                _, where = self._where(i)
                return FrameError(f"{where}: {self._value_text(s, v)} is not a finite number",
                                  message_name=self.name, signal_name=s.name, value=v,
                                  allowed=s.range_text())
        return FrameError(f"{self.name}: cannot encode {values!r}: {exc}",
                          message_name=self.name)

    def _not_encodable_bound(self, where: dict, exc: Exception) -> FrameError:
        """A bound encoder's failure: the signal values it computed, as ``encode`` says them."""
        values = tuple(where.get(f"_v{i}") for i in range(len(self.signal_names)))
        if any(f"_v{i}" not in where for i in range(len(values))):
            return FrameError(f"{self.name}: cannot encode: {exc}", message_name=self.name)
        return self._not_encodable(values, exc)

    def _bad_length(self, data: bytes) -> FrameError:
        return FrameError(f"{self.name}: data is {len(data)} bytes, expected {self.dlc}",
                          message_name=self.name, value=bytes(data), allowed=str(self.dlc))


class FrameCodec:
    """Every message of a DBC, compiled; look messages up by name or frame id.

    Signal order (of positional values and ``signal_names``) is that of cantools'
    ``Message.signals``: ``from_dbc`` loads with cantools' default, sorted by start bit, which
    in crane.dbc is also the order of the SG_ lines.
    """

    def __init__(self, layouts: Iterable[MessageLayout], source: str = "<layouts>"):
        self.source = source
        self._layouts = {m.name: m for m in layouts}
        self._strict = {name: MessageCodec(m) for name, m in self._layouts.items()}
        self._by_id: dict[int, MessageCodec] = {}
        for m in self._strict.values():
            if m.frame_id in self._by_id:
                raise FrameError(f"{source}: {m.name} and {self._by_id[m.frame_id].name} "
                                 f"share frame id 0x{m.frame_id:X}", message_name=m.name)
            self._by_id[m.frame_id] = m
        self._saturating: dict[tuple[str, frozenset[str]], MessageCodec] = {}

    @classmethod
    def from_dbc(cls, path: str | Path = DEFAULT_DBC) -> FrameCodec:
        import cantools

        try:
            db = cantools.database.load_file(str(path), database_format="dbc", strict=True)
        except (OSError, cantools.database.Error) as e:
            raise FrameError(f"{path}: cannot load the DBC: {e}") from e
        return cls.from_database(db, source=str(path))

    @classmethod
    def from_database(cls, db, source: str = "<database>") -> FrameCodec:
        """Compile the messages of a loaded ``cantools.database.can.Database``."""
        return cls((message_layout(m) for m in db.messages), source=source)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._layouts)

    def message(self, name: str, *, saturate: bool | Iterable[str] = False) -> MessageCodec:
        """The compiled codec of message ``name``; ``saturate`` clamps instead of raising,
        for every signal (``True``) or for the signals named."""
        strict = self._strict.get(name)
        if strict is None:
            raise FrameError(f"{self.source}: no message {name!r} (messages: "
                             f"{', '.join(self._layouts)})", message_name=name)
        if saturate is False:
            return strict
        names = frozenset(strict.signal_names if saturate is True else saturate)
        if not names:
            return strict
        unknown = sorted(names - set(strict.signal_names))
        if unknown:
            raise FrameError(f"{name}: cannot saturate unknown signal(s) {', '.join(unknown)} "
                             f"(signals: {', '.join(strict.signal_names)})", message_name=name)
        key = (name, names)
        if key not in self._saturating:
            self._saturating[key] = MessageCodec(self._layouts[name], names)
        return self._saturating[key]

    def message_by_id(self, frame_id: int) -> MessageCodec:
        try:
            return self._by_id[frame_id]
        except KeyError:
            raise FrameError(f"{self.source}: no message with frame id 0x{frame_id:03X}",
                             value=frame_id) from None

    def encode(self, name: str, values: Mapping[str, float], *,
               saturate: bool | Iterable[str] = False) -> bytes:
        return self.message(name, saturate=saturate).encode_values(values)

    def decode(self, name: str, data: bytes) -> dict[str, int | float]:
        return self.message(name).decode_values(data)

    def decode_id(self, arbitration_id: int, data: bytes) -> tuple[str, dict[str, int | float]]:
        m = self.message_by_id(arbitration_id)
        return m.name, m.decode_values(data)

"""The compiled frame codec against cantools (the oracle) and against MIL's ``quantise``.

The codec is exercised on a fixture DBC (``tests/data/codec_fixture.dbc``: the frames of an
earlier bench, with signals of 12 and 4 bits across byte boundaries, which the bit-packing
path needs) and on a synthetic one; ``configs/crane.dbc`` itself is generated from the
CANopen network file and tested in ``test_canopen.py``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.plant.effects import quantise
from hil.bus.codec import DEFAULT_DBC, FrameCodec, SignalLayout
from hil.errors import FrameError

ROOT = Path(__file__).resolve().parents[1]
DBC = ROOT / "tests" / "data" / "codec_fixture.dbc"
CODEC = FrameCodec.from_dbc(DBC)
DB = cantools.database.load_file(str(DBC))
NAMES = CODEC.names

EXPECTED = {  # name: (frame id, DLC, sender, signal names in start-bit = SG_ line order)
    "SYNC": (0x080, 1, "CONTROLLER", ("sync_counter",)),
    "DRIVE_EMCY": (0x081, 8, "DRIVE", ("error_code", "error_register", "sync_counter")),
    "DRIVE_TPDO1": (0x181, 8, "DRIVE",
                    ("statusword", "position_actual", "force_actual", "sync_counter")),
    "ENCODER_TPDO1": (0x182, 5, "ENCODER", ("angle", "sync_counter")),
    "DRIVE_RPDO1": (0x201, 7, "CONTROLLER", ("controlword", "target_force", "sync_counter")),
}

# A DBC of our own to reach what crane.dbc does not use: offsets, integer factors, a DBC
# range narrower than the type, odd lengths across byte boundaries, and the struct path.
SYNTHETIC_DBC = """VERSION ""
NS_ :
BS_:
BU_: A B
BO_ 256 ODD: 6 A
 SG_ temp : 3|7@1- (0.5,-40) [-72|-8.5] "degC" B
 SG_ gain : 10|9@1+ (2,10) [10|1032] "" B
 SG_ level : 19|8@1+ (1,0) [0|100] "%" B
 SG_ wide : 27|21@1- (0.01,0.5) [-10485.26|10486.25] "V" B
BO_ 257 ALIGNED: 8 A
 SG_ a : 8|16@1- (0.1,5) [-3271.8|3281.7] "A" B
 SG_ b : 32|32@1+ (1,0) [0|4294967295] "" B
BO_ 258 SHUFFLED: 4 A
 SG_ hi : 16|16@1+ (1,0) [0|65535] "" B
 SG_ lo : 0|8@1- (1,0) [-128|127] "" B
BO_ 259 SHUFFLED_SCALED: 4 A
 SG_ hi : 16|16@1- (0.5,0) [-16384|16383.5] "" B
 SG_ lo : 8|8@1+ (1,0) [0|255] "" B
"""


def _value(s: SignalLayout):
    """Physical values in range: exact grid points and arbitrary floats."""
    grid = st.integers(s.raw_min, s.raw_max).map(lambda r: r * s.factor + s.offset)
    if s.decodes_to_int:
        return grid
    lo, hi = sorted((s.physical_min, s.physical_max))
    return st.one_of(grid, st.floats(lo, hi, allow_nan=False))


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory) -> tuple[FrameCodec, cantools.database.can.Database]:
    path = tmp_path_factory.mktemp("dbc") / "synthetic.dbc"
    path.write_text(SYNTHETIC_DBC)
    return FrameCodec.from_dbc(path), cantools.database.load_file(str(path))


def _check_against_cantools(codec, db, name, data):
    m = codec.message(name)
    values = tuple(data.draw(_value(s), label=s.name) for s in m.layout.signals)
    named = dict(zip(m.signal_names, values))
    frame = m.encode(*values)
    assert frame == db.encode_message(name, named, scaling=True, strict=True)
    assert codec.encode(name, named) == frame
    payload = data.draw(st.binary(min_size=m.dlc, max_size=m.dlc), label="payload")
    for raw in (frame, payload):
        ours = dict(zip(m.signal_names, m.decode(raw)))
        theirs = db.decode_message(m.frame_id, raw)
        assert ours == theirs
        assert {k: type(v) for k, v in ours.items()} == {k: type(v) for k, v in theirs.items()}
        assert codec.decode_id(m.frame_id, raw) == (name, ours)


# --- the DBC ---

def test_fixture_dbc_has_exactly_its_messages():
    assert {m.name: m.frame_id for m in DB.messages} == {n: e[0] for n, e in EXPECTED.items()}
    for name, (frame_id, dlc, sender, signals) in EXPECTED.items():
        m = DB.get_message_by_name(name)
        assert (m.length, m.senders, tuple(s.name for s in m.signals)) == (dlc, [sender], signals)
        assert m.comment
        assert not m.is_extended_frame


@pytest.mark.parametrize("name", NAMES)
def test_dbc_ranges_are_the_raw_ranges_and_every_signal_is_documented(name):
    for s in DB.get_message_by_name(name).signals:
        n = s.length
        lo, hi = (-(1 << (n - 1)), (1 << (n - 1)) - 1) if s.is_signed else (0, (1 << n) - 1)
        assert s.byte_order == "little_endian"
        assert s.minimum == pytest.approx(lo * s.scale + s.offset, rel=1e-12)
        assert s.maximum == pytest.approx(hi * s.scale + s.offset, rel=1e-12)
        assert s.comment, f"{name}.{s.name} has no CM_"


def test_drive_tpdo1_layout():
    signals = {s.name: s for s in DB.get_message_by_name("DRIVE_TPDO1").signals}
    assert (signals["force_actual"].scale, signals["force_actual"].unit) == (0.25, "N")
    assert (signals["force_actual"].minimum, signals["force_actual"].maximum) == (-512, 511.75)
    assert (signals["sync_counter"].start, signals["sync_counter"].length) == (60, 4)
    assert (signals["position_actual"].scale, signals["position_actual"].unit) == (1e-6, "m")


def test_default_dbc_is_the_crane_dbc():
    assert DEFAULT_DBC == ROOT / "configs" / "crane.dbc"


# --- against cantools ---

@pytest.mark.parametrize("name", NAMES)
@settings(deadline=None, max_examples=300)
@given(data=st.data())
def test_matches_cantools(name, data):
    _check_against_cantools(CODEC, DB, name, data)


@pytest.mark.parametrize("name", ["ODD", "ALIGNED", "SHUFFLED", "SHUFFLED_SCALED"])
@settings(deadline=None, max_examples=300)
@given(data=st.data())
def test_matches_cantools_on_offsets_and_odd_layouts(synthetic, name, data):
    _check_against_cantools(*synthetic, name, data)


def test_layout_paths():
    formats = {n: CODEC.message(n).layout.struct_format for n in NAMES}
    assert formats == {"SYNC": "<B", "DRIVE_EMCY": "<HBBxxxx", "DRIVE_TPDO1": None,
                       "ENCODER_TPDO1": "<iB", "DRIVE_RPDO1": "<HiB"}


def test_struct_fields_follow_the_start_bits_not_the_signal_order(synthetic, tmp_path):
    codec, db = synthetic
    assert codec.message("ALIGNED").layout.struct_format == "<xhxI"
    assert codec.message("SHUFFLED").signal_names == ("lo", "hi")   # cantools sorts
    path = tmp_path / "shuffled.dbc"
    path.write_text(SYNTHETIC_DBC)
    unsorted = cantools.database.load_file(str(path), sort_signals=None)
    m = FrameCodec.from_database(unsorted).message("SHUFFLED")
    assert (m.signal_names, m.layout.struct_format) == (("hi", "lo"), "<bxH")
    scaled = FrameCodec.from_database(unsorted).message("SHUFFLED_SCALED")
    frame = scaled.encode(-3.5, 7)
    assert frame == db.encode_message("SHUFFLED_SCALED", {"hi": -3.5, "lo": 7})
    assert scaled.decode(frame) == (-3.5, 7)
    assert m.encode(0x1234, -2) == bytes([0xFE, 0x00, 0x34, 0x12])
    assert m.decode(bytes([0xFE, 0x00, 0x34, 0x12])) == (0x1234, -2)


def test_signal_order_and_metadata():
    for name, (frame_id, dlc, _, signals) in EXPECTED.items():
        m = CODEC.message(name)
        assert (m.frame_id, m.dlc, m.signal_names) == (frame_id, dlc, signals)
        assert CODEC.message_by_id(frame_id) is m
    assert CODEC.message("DRIVE_TPDO1").units == ("", "m", "N", "")


# --- MIL equivalence: the frame carries exactly quantise(value, factor) ---

@pytest.mark.parametrize("name", NAMES)
@settings(deadline=None, max_examples=300)
@given(data=st.data())
def test_round_trip_is_quantise(name, data):
    m = CODEC.message(name)
    values = []
    for s in m.layout.signals:
        lo, hi = sorted((s.physical_min, s.physical_max))
        values.append(data.draw(st.floats(lo, hi, allow_nan=False), label=s.name))
    decoded = m.decode(m.encode(*values))
    for s, v, d in zip(m.layout.signals, values, decoded):
        assert d == quantise(v, s.factor), s.name     # exact: ==, not approx


@settings(deadline=None, max_examples=500)
@given(force_n=st.floats(-2000.0, 2000.0, allow_nan=False),
       x_m=st.floats(-50.0, 50.0, allow_nan=False),
       phi_rad=st.floats(-1.6, 1.6, allow_nan=False))
def test_frames_carry_what_mil_computes(force_n, x_m, phi_rad):
    rpdo = CODEC.message("DRIVE_RPDO1")
    assert rpdo.decode(rpdo.encode(0x0F, force_n, 7))[1] == quantise(force_n, 1e-3)
    enc = CODEC.message("ENCODER_TPDO1")
    assert enc.decode(enc.encode(phi_rad, 7))[0] == quantise(phi_rad, 1e-6)
    tpdo = CODEC.message("DRIVE_TPDO1", saturate={"force_actual"})
    _, x, f, _ = tpdo.decode(tpdo.encode(0x0237, x_m, force_n, 7 % 16))
    assert x == quantise(x_m, 1e-6)
    assert f == quantise(min(max(force_n, -512.0), 511.75), 0.25)


# --- strictness ---

def test_out_of_range_message_wording():
    with pytest.raises(FrameError) as e:
        CODEC.encode("DRIVE_RPDO1", {"controlword": 0x0F, "target_force": 3e6,
                                     "sync_counter": 1})
    assert str(e.value) == ("DRIVE_RPDO1.target_force: 3000000.0 N is outside "
                            "-2147483.648..2147483.647")
    assert (e.value.message_name, e.value.signal_name, e.value.value, e.value.allowed) == \
        ("DRIVE_RPDO1", "target_force", 3e6, "-2147483.648..2147483.647")


@pytest.mark.parametrize("name", NAMES)
def test_out_of_range_raises_naming_the_signal(name):
    m = CODEC.message(name)
    inside = [s.physical_min for s in m.layout.signals]
    for i, s in enumerate(m.layout.signals):
        for raw in (s.raw_min - 1, s.raw_max + 1):
            values = list(inside)
            values[i] = raw * s.factor + s.offset
            with pytest.raises(FrameError, match=rf"^{name}\.{s.name}: .* is outside "
                                                 rf"{s.range_text()}$") as e:
                m.encode(*values)
            assert e.value.signal_name == s.name


def test_half_a_step_beyond_the_range_encodes_to_the_end():
    m = CODEC.message("DRIVE_TPDO1")
    assert m.decode(m.encode(0, 0.0, 511.75 + 0.1, 0))[2] == 511.75
    with pytest.raises(FrameError, match="force_actual: 511.9 N is outside -512..511.75"):
        m.encode(0, 0.0, 511.9, 0)


def test_dbc_range_narrower_than_the_type_is_enforced(synthetic):
    codec, _ = synthetic
    m = codec.message("ODD")
    with pytest.raises(FrameError, match=r"ODD\.level: 101 % is outside 0\.\.100"):
        m.encode(-40.0, 10, 101, 0.5)
    assert codec.message("ODD", saturate={"level"}).decode(m.encode(-40.0, 10, 100, 0.5))[2] \
        == 100


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), "1.0", None])
def test_non_numbers_raise_naming_the_signal(bad):
    with pytest.raises(FrameError, match=r"^ENCODER_TPDO1\.angle: .* is not a finite number"):
        CODEC.message("ENCODER_TPDO1").encode(bad, 0)
    with pytest.raises(FrameError, match=r"DRIVE_TPDO1\.force_actual"):
        CODEC.message("DRIVE_TPDO1", saturate=True).encode(0, 0.0, bad, 0)


def test_dict_api_rejects_missing_and_unknown_signals():
    with pytest.raises(FrameError, match="missing sync_counter; unknown sync"):
        CODEC.encode("ENCODER_TPDO1", {"angle": 0.1, "sync": 3})
    with pytest.raises(FrameError, match="no message 'NOPE'"):
        CODEC.message("NOPE")


# --- saturation ---

def test_saturate_clamps_only_the_signals_named():
    tpdo = CODEC.message("DRIVE_TPDO1", saturate={"force_actual"})
    assert tpdo.decode(tpdo.encode(0x0237, 1.0, 1e4, 3)) == (0x0237, 1.0, 511.75, 3)
    assert tpdo.decode(tpdo.encode(0x0237, 1.0, -1e4, 3)) == (0x0237, 1.0, -512.0, 3)
    with pytest.raises(FrameError, match=r"DRIVE_TPDO1\.sync_counter: 16 is outside 0\.\.15"):
        tpdo.encode(0x0237, 1.0, 1e4, 16)
    with pytest.raises(FrameError, match="force_actual"):
        CODEC.message("DRIVE_TPDO1").encode(0x0237, 1.0, 1e4, 3)
    assert CODEC.message("DRIVE_TPDO1", saturate={"force_actual"}) is tpdo   # cached


def test_saturate_per_call_on_the_positional_encoder():
    tpdo = CODEC.message("DRIVE_TPDO1")
    assert tpdo.decode(tpdo.encode(70000, 1e5, -1e4, 99, saturate=True)) == \
        (0xFFFF, 2147483647 * 1e-6, -512.0, 15)
    with pytest.raises(FrameError, match="statusword"):
        tpdo.encode(70000, 1e5, -1e4, 99, saturate=False)
    some = CODEC.message("DRIVE_TPDO1", saturate={"force_actual"})
    assert some.encode(70000, 0.0, 0.0, 0, saturate=True) == tpdo.encode(0xFFFF, 0.0, 0.0, 0)


def test_saturate_per_call_and_for_the_whole_message():
    frame = CODEC.encode("DRIVE_RPDO1", {"controlword": 1e6, "target_force": -1e9,
                                         "sync_counter": -5}, saturate=True)
    assert CODEC.decode("DRIVE_RPDO1", frame) == {
        "controlword": 0xFFFF, "target_force": -2147483648 * 0.001, "sync_counter": 0}
    with pytest.raises(FrameError, match="cannot saturate unknown signal"):
        CODEC.message("DRIVE_RPDO1", saturate={"force"})


# --- lengths and ids ---

@pytest.mark.parametrize("name", NAMES)
def test_wrong_data_length_raises(name):
    m = CODEC.message(name)
    for n in (m.dlc - 1, m.dlc + 1):
        with pytest.raises(FrameError, match=rf"^{name}: data is {n} bytes, expected {m.dlc}$"):
            m.decode(bytes(n))
        with pytest.raises(FrameError):
            CODEC.decode_id(m.frame_id, bytearray(n))
    assert len(m.encode(*[s.physical_min for s in m.layout.signals])) == m.dlc


def test_unknown_frame_id_raises():
    with pytest.raises(FrameError, match="no message with frame id 0x7E5"):
        CODEC.decode_id(0x7E5, bytes(8))


def test_decodes_bytearray_and_memoryview():
    m = CODEC.message("DRIVE_TPDO1")
    frame = m.encode(0x0237, -1.5, 12.25, 9)
    assert m.decode(bytearray(frame)) == m.decode(memoryview(frame)) == (0x0237, -1.5, 12.25, 9)


# --- what the codec refuses to compile ---

def _dbc(tmp_path: Path, signals: str, extra: str = "") -> Path:
    path = tmp_path / "bad.dbc"
    path.write_text(f'VERSION ""\nNS_ :\nBS_:\nBU_: A B\nBO_ 300 BAD: 8 A\n{signals}\n{extra}')
    return path


def test_big_endian_is_refused_at_load(tmp_path):
    path = _dbc(tmp_path, ' SG_ ok : 0|8@1+ (1,0) [0|255] "" B\n'
                          ' SG_ motorola : 23|16@0+ (1,0) [0|65535] "" B')
    with pytest.raises(FrameError, match=r"BAD\.motorola: byte order big_endian"):
        FrameCodec.from_dbc(path)


def test_multiplexed_is_refused_at_load(tmp_path):
    path = _dbc(tmp_path, ' SG_ mux M : 0|8@1+ (1,0) [0|255] "" B\n'
                          ' SG_ page0 m0 : 8|16@1+ (1,0) [0|65535] "" B\n'
                          ' SG_ page1 m1 : 8|16@1+ (1,0) [0|65535] "" B')
    with pytest.raises(FrameError, match=r"BAD: multiplexed .* \(multiplexer mux\)"):
        FrameCodec.from_dbc(path)


def test_float_signal_is_refused_at_load(tmp_path):
    path = _dbc(tmp_path, ' SG_ f : 0|32@1- (1,0) [0|0] "" B', "SIG_VALTYPE_ 300 f : 1;\n")
    with pytest.raises(FrameError, match=r"BAD\.f: IEEE float"):
        FrameCodec.from_dbc(path)


def test_missing_dbc_raises_frame_error(tmp_path):
    with pytest.raises(FrameError, match="cannot load the DBC"):
        FrameCodec.from_dbc(tmp_path / "none.dbc")


def test_codec_imports_neither_python_can_nor_cantools():
    code = "import sys, hil.bus.codec; print('can' in sys.modules, 'cantools' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_a_bound_encoder_encodes_its_expressions_as_encode_does_and_says_errors_alike():
    """``bound_encoder``: the caller's conversion compiled in (the controller's newtons into
    the RPDO's units), the same bytes and the same errors as ``encode`` of the values."""
    m = CODEC.message("DRIVE_RPDO1")  # controlword, the target force, a third signal
    force = m.signal_names[1]
    exprs = {"controlword": "controlword", force: "force_n / _n_per"}
    bound = m.bound_encoder(("controlword", "force_n"),
                            tuple(exprs.get(n, "0") for n in m.signal_names), {"_n_per": 0.5})
    for cw, force_n in ((0x0F, 0.0), (0x0F, 123.4), (0x06, -1638.35), (0, 1e-9)):
        values = {"controlword": cw, force: force_n / 0.5}
        assert bound(cw, force_n) == m.encode(*(values.get(n, 0) for n in m.signal_names))
    with pytest.raises(FrameError, match=rf"^DRIVE_RPDO1\.{force}: .* is not a finite"):
        bound(0x0F, float("nan"))
    with pytest.raises(FrameError, match=rf"^DRIVE_RPDO1\.{force}: .* is outside"):
        bound(0x0F, 1e9)
    with pytest.raises(FrameError, match=f"1 values for {len(m.signal_names)} signals"):
        m.bound_encoder(("controlword",), ("controlword",))

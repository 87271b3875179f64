"""What keeps a recorded hour at 1 kHz within its disk: signals.csv's shortest exact numbers,
the node tables' compressed blocks, one Rerun entity per node."""

import os

import numpy as np

from hil.recording.layout import DRIVE_LAYOUT, blueprint_series, node_series
from hil.recording.rrd import read_recording, recording_labels, write_recording
from hil.rundir.files import CSV_BLOCK_ROWS, read_signals, signals_csv, write_run
from hil.rundir.schema import CONTROLLER, DRIVE, Schema, Table
from hil.rundir.stream import read_stream, write_table

SPECIAL = [0.0, -0.0, 1.0, -200.0, 0.2, 2.24, 1e300, 5e-324, 1e-05, 123456789012345680.0,
           np.nan, np.inf, -np.inf, 0.1 + 0.2]


def test_signals_csv_reads_back_bit_for_bit_in_its_shortest_text(tmp_path):
    rng = np.random.default_rng(3)
    rows = CSV_BLOCK_ROWS + 17  # more than one piece
    array = rng.standard_normal((rows, 3)) * 10.0 ** rng.integers(-300, 300, (rows, 3))
    array[: len(SPECIAL), 0] = SPECIAL
    array[:, 2] = np.round(array[:, 2])  # integral numbers
    table = Table(Schema("signals", ("t", "x", "n")), array)
    write_run(tmp_path, table, {})
    back = read_signals(tmp_path / "signals.csv")
    assert back.columns == table.columns
    assert np.array_equal(back.array.view(np.int64), array.view(np.int64))  # -0.0 and nan too
    text = b"".join(signals_csv(Table(Schema("signals", ("a", "b")),
                                      np.array([[0.2, 1.0], [-0.0, 2.24]]))))
    assert text == b"a,b\n0.2,1\n-0,2.24\n"


def _smooth(columns, rows=5000):
    t = np.arange(rows) * 1e-3
    return np.column_stack([np.sin(t * (k + 1)) for k in range(len(columns))])


def test_node_tables_are_compressed_and_read_back_equal(tmp_path):
    # a drive's columns are much like this: counters, states and set-points that step
    array = np.floor(_smooth(DRIVE.columns) * 50.0)
    path = write_table(tmp_path / "drive.arrow", "drive", Table(DRIVE, array))
    content = read_stream(path)
    assert content.complete and np.array_equal(content.table.array, array)
    assert os.path.getsize(path) < 0.5 * array.nbytes  # the values alone, uncompressed


def test_each_node_is_one_entity_whose_series_are_its_signals(tmp_path):
    import rerun.chunk as rrc

    columns = CONTROLLER.extended(("theta_f_0", "theta_f_1")).columns
    tables = {"drive": Table(DRIVE, _smooth(DRIVE.columns, 300)),
              "controller": Table(CONTROLLER.extended(("theta_f_0", "theta_f_1")),
                                    _smooth(columns, 300))}
    for table in tables.values():
        table.array[:, table.columns.index("seq")] = np.arange(300)
    path = write_recording(tmp_path / "recording.rrd", "rid", tables)
    scalar_entities = {str(c.entity_path) for c in rrc.RrdReader(str(path)).store().stream()
                       if not c.is_static and "Scalars:scalars" in c.to_record_batch().schema.names}
    assert scalar_entities == {"/drive", "/controller"}
    rec = read_recording(path)
    for entity, names in DRIVE_LAYOUT:
        name = names[0].split("*")[0]
        scale = 1e6 if "*" in names[0] else 1.0
        assert np.array_equal(rec["/" + entity]["values"][:, 0],
                              tables["drive"][name] * scale), entity
    assert rec["/controller/theta_f"]["values"].shape == (300, 2)
    assert np.array_equal(rec["/controller/theta_f"]["cycle"], np.arange(300))
    assert recording_labels(path)["controller/theta_f"] == "controller/theta_f[0]"


def test_the_blueprint_shows_each_view_only_its_signals():
    series = blueprint_series("controller", CONTROLLER.extended(("theta_f_0",)).columns)
    drive = series["drive"]
    shown = drive.visible({"plant/x"})
    assert sum(shown) == 1 and drive.signals[shown.index(True)] == "plant/x"
    labelled = node_series("drive", DRIVE.columns, {"plant/x": "x (FMU: pos)"})
    assert labelled.names[labelled.signals.index("plant/x")] == "x (FMU: pos)"
    assert len(labelled.names) == len(drive.names) == len(drive.columns)

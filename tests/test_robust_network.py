"""A network file and its EDS files are checked completely before any process starts (issue 17,
item 5): a mapped object that does not exist, a PDO over 64 bits, an RPDO of a read-only
object, an SDO write the object refuses, a PDO number without its objects and a truncated EDS
are problems listed together, each naming its file, exit 2 with nothing run. Before, each was
a ``KeyError`` after every process started (or found one at a time)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from hil.canopen.network import load_network
from hil.cli import main
from hil.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
CANOPEN = ROOT / "configs" / "canopen"


def _network(tmp_path: Path, edit=None) -> Path:
    """A copy of the shipped network and its EDS files in tmp_path, ``edit``ed as data."""
    for f in CANOPEN.iterdir():
        shutil.copy(f, tmp_path / f.name)
    path = tmp_path / "crane.yaml"
    if edit is not None:
        data = yaml.safe_load(path.read_text())
        edit(data)
        path.write_text(yaml.safe_dump(data))
    return path


def _problems(path: Path) -> list[str]:
    with pytest.raises(ConfigError) as exc:
        load_network(str(path))
    assert exc.value.source == str(path)
    return exc.value.problems


def test_the_shipped_network_has_no_problem():
    assert load_network().nodes["drive"].node_id == 1


def _drive(data) -> dict:
    return data["nodes"]["drive"]


def test_a_mapped_object_that_does_not_exist(tmp_path):
    def edit(d):
        _drive(d)["tpdo"][1]["mapping"].append({"index": 0x6099, "sub_index": 0})
    eds = tmp_path / "crane_drive.eds"
    assert _problems(_network(tmp_path, edit)) == [
        f"{eds}: nodes.drive: tpdo.1.mapping: 0x6099:0 is not in its object dictionary"]


def test_a_pdo_over_64_bits(tmp_path):
    def edit(d):  # 16 + 32 + 16 + 32 bits
        _drive(d)["tpdo"][1]["mapping"].append({"index": 0x6064, "sub_index": 0})
    assert _problems(_network(tmp_path, edit)) == [
        f"{tmp_path / 'crane_drive.eds'}: nodes.drive: tpdo.1.mapping holds 96 bits: a CAN "
        "frame carries at most 64"]


def test_an_rpdo_of_a_read_only_object_and_sdo_writes_the_object_refuses(tmp_path):
    def edit(d):
        _drive(d)["rpdo"][1]["mapping"][0] = {"index": 0x6041, "sub_index": 0}
        _drive(d)["sdo"] = [{"index": 0x6041, "sub_index": 0, "value": 1},
                            {"index": 0x6060, "sub_index": 0, "value": 300}]
    eds = tmp_path / "crane_drive.eds"
    assert _problems(_network(tmp_path, edit)) == [
        f"{eds}: nodes.drive: rpdo.1.mapping: 0x6041:0 (Statusword) is ro: the bench must "
        "write it",
        f"{eds}: nodes.drive: sdo[0]: 0x6041:0 (Statusword) is ro: the bench must write it",
        f"{eds}: nodes.drive: sdo[1]: value 300 does not fit 0x6060:0's data type"]


def test_a_pdo_number_the_device_lacks_and_auto_beyond_the_predefined_set(tmp_path):
    def edit(d):
        _drive(d)["tpdo"][3] = {"mapping": [{"index": 0x6041, "sub_index": 0}]}
        _drive(d)["tpdo"][5] = {"mapping": []}
    eds = tmp_path / "crane_drive.eds"
    problems = _problems(_network(tmp_path, edit))
    assert problems == [
        "nodes.drive.tpdo.5.cob_id: 'auto' exists for PDOs 1..4 only (the predefined "
        "connection set); give the COB-ID",
        f"{eds}: nodes.drive: tpdo.3: 0x1802 is not in its object dictionary (no TPDO 3)",
        f"{eds}: nodes.drive: tpdo.3: 0x1A02 is not in its object dictionary (no TPDO 3)",
        f"{eds}: nodes.drive: tpdo.5: 0x1804 is not in its object dictionary (no TPDO 5)",
        f"{eds}: nodes.drive: tpdo.5: 0x1A04 is not in its object dictionary (no TPDO 5)"]


def test_a_truncated_eds_names_its_file_and_every_object_it_lacks(tmp_path):
    path = _network(tmp_path)
    eds = tmp_path / "crane_drive.eds"
    text = eds.read_text()  # cut where the CiA 402 objects begin: every CiA 301 one is there
    eds.write_text(text[:text.index("\n[6")])
    problems = _problems(path)
    assert problems and all(p.startswith(f"{eds}: nodes.drive: ") for p in problems)
    assert f"{eds}: nodes.drive: 0x6076:0 is not in its object dictionary" in problems
    assert f"{eds}: nodes.drive: tpdo.1.mapping: 0x6064:0 is not in its object dictionary" \
        in problems


def test_an_eds_that_does_not_load_names_its_file(tmp_path):
    path = _network(tmp_path)
    (tmp_path / "crane_encoder.eds").write_text("[1000]\nDataType=zz\n")
    problems = _problems(path)
    assert problems[0].startswith(f"{tmp_path / 'crane_encoder.eds'}: not a loadable EDS")


def test_a_bad_network_stops_the_run_before_anything_starts(tmp_path, capsys):
    def edit(d):
        _drive(d)["tpdo"][1]["mapping"].append({"index": 0x6099, "sub_index": 0})
        d["nodes"]["encoder"]["tpdo"][1]["mapping"].append({"index": 0x6004, "sub_index": 0})
        d["nodes"]["encoder"]["tpdo"][1]["mapping"].append({"index": 0x6004, "sub_index": 0})
    net = _network(tmp_path, edit)
    code = main(["run", str(ROOT / "configs" / "paper_fig3.yaml"), "--bus", "virtual",
                 "--mode", "lockstep", "--network", str(net), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2
    assert "0x6099:0 is not in its object dictionary" in err
    assert "tpdo.1.mapping holds 96 bits" in err
    assert not (tmp_path / "out").exists()

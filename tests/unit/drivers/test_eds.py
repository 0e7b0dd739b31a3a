"""The shipped EDS files: readable by canopen, accepted by lely's dcfchk, up to date with
tools/make_eds.py, and holding every object the layout maps (PDO-mappable, right type)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import os
from pathlib import Path

import canopen
import pytest

from drivers.canopen.eds_cache import import_od
from drivers.layout import EDS_DIR, load_layout, load_od, pdo_codec

ROOT = Path(__file__).resolve().parents[3]
FILES = sorted(EDS_DIR.glob("*.eds"))
DCFCHK = shutil.which("dcfchk") or (str(Path(sys.executable).with_name("dcfchk"))
                                    if Path(sys.executable).with_name("dcfchk").exists() else None)


def test_three_devices_ship() -> None:
    assert [f.name for f in FILES] == ["agc_drive.eds", "agc_encoder.eds", "agc_pressure.eds"]


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_canopen_imports_it(path: Path) -> None:
    od = canopen.import_od(str(path), 5)
    for index in (0x1000, 0x1001, 0x1017, 0x1018, 0x1800, 0x1A00):
        assert index in od
    assert od[0x1800][1].default == 0x185  # $NODEID+0x180 evaluated


@pytest.mark.skipif(DCFCHK is None, reason="lely dcf-tools (dcfchk) is not installed")
@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_dcfchk_accepts_it(path: Path) -> None:
    r = subprocess.run([DCFCHK, "-n", "5", str(path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr


@pytest.mark.skipif(DCFCHK is None, reason="lely dcf-tools (dcfchk) is not installed")
def test_dcfchk_rejects_a_damaged_copy(tmp_path: Path) -> None:
    text = (EDS_DIR / "agc_drive.eds").read_text()
    bad = tmp_path / "bad.eds"
    bad.write_text(text.replace("SubNumber=3", "SubNumber=7"))  # sub-objects missing
    r = subprocess.run([DCFCHK, "-n", "5", str(bad)], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0


def test_files_are_up_to_date_with_the_generator() -> None:
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "make_eds.py"), "--check"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr


def test_every_mapped_object_of_the_layout_is_in_the_eds() -> None:
    layout = load_layout("mill")
    for name, spec in layout.nodes.items():
        od = load_od(name, spec)
        for kind, pdos in (("rpdo", spec.rpdo), ("tpdo", spec.tpdo)):
            for num, pdo in pdos.items():
                codec = pdo_codec(name, kind, num, spec, pdo, od)
                assert codec.size <= 8


def test_a_parsed_eds_is_each_callers_own_and_an_edited_file_is_parsed_again(tmp_path: Path) -> None:
    path = tmp_path / "drive.eds"
    text = (EDS_DIR / "agc_drive.eds").read_text()
    path.write_text(text)
    first, second = import_od(str(path), 5), import_od(str(path), 5)
    assert first[0x1017] is not second[0x1017]
    first[0x1017].default = 12345  # a node writing into its dictionary
    assert second[0x1017].default != 12345
    edited = text.replace("ParameterName=Producer heartbeat time", "ParameterName=Edited")
    assert edited != text, "the EDS names 0x1017 as the test expects"
    path.write_text(edited)
    st = os.stat(path)  # same size class, a later modification time
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    assert import_od(str(path), 5)[0x1017].name == "Edited"

"""The sdsm/bsm/map commands, through ``coopdrive``'s own entry point."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from coopdrive.cli import main

DATA = Path(__file__).parent / "data"


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as e:  # argparse: --help (0) and bad flag values (2)
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def test_decode_hex_prints_json_with_j2735_names(capsys, sdsm_vectors):
    code, out, err = run(["sdsm", "decode", sdsm_vectors[4].hex()], capsys)
    assert code == 0 and err == ""
    doc = json.loads(out)
    assert doc["messageId"] == 41
    obj = doc["value"]["objects"][0]["detObjCommon"]
    assert (obj["objectID"], obj["pos"]["offsetX"], obj["speed"]) == (1, -11, 70)
    assert doc["value"]["sourceID"] == "31323334"


def test_decode_a_file_of_hex_lines_and_encode_back(capsys, tmp_path, sdsm_vectors):
    code, out, _ = run(["sdsm", "decode", str(DATA / "sdsm-v2xhub.hex"), "--json"], capsys)
    lines = out.strip().splitlines()
    assert code == 0 and len(lines) == 6
    for line, frame in zip(lines, sdsm_vectors):
        path = tmp_path / "m.json"
        path.write_text(line)
        code, out, _ = run(["sdsm", "encode", str(path)], capsys)
        assert code == 0 and out.strip() == frame.hex()


def test_decode_long_hex_and_stdin(capsys, monkeypatch, map_vector, sdsm_vectors):
    code, out, _ = run(["map", "decode", map_vector.hex(), "--json"], capsys)  # longer than a file name may be
    assert code == 0 and json.loads(out)["messageId"] == 18
    monkeypatch.setattr("sys.stdin", io.TextIOWrapper(io.BytesIO(sdsm_vectors[1].hex().encode())))
    code, out, _ = run(["sdsm", "decode", "-", "--json"], capsys)
    assert code == 0 and json.loads(out)["value"]["objects"][0]["detObjOptData"]["detVeh"]["height"] == 70


def test_decode_a_binary_file_and_the_map(capsys, tmp_path, map_vector):
    path = tmp_path / "map.uper"
    path.write_bytes(map_vector)
    code, out, _ = run(["map", "decode", str(path), "--json"], capsys)
    assert code == 0 and len(json.loads(out)["value"]["intersections"][0]["laneSet"]) == 16


@pytest.mark.parametrize("argv, message", [
    (["sdsm", "decode", "0029"], "error: input: MessageFrame: 2 bytes is too short (a frame has at least 3)"),
    (["sdsm", "decode", "zz"], "error: zz: not a file, and not hex digits"),
    (["sdsm", "decode", "00293"], "error: input: odd number of hex digits (5)"),
    (["bsm", "decode", "00293400313233343fdf9f2330dd90da406b49d200d693a3fe00000000014011800057700bffa3ff5b"
      "fef80011800c80000a0282805000"], "error: input: messageId=41 carries a SDSM, expected a BSM (20)"),
    (["sdsm", "size", "--objects", "300"], "error: --objects: got '300', expected an integer in 1..256"),
    (["sdsm", "size", "--objects", "many"], "error: --objects: got 'many', expected an integer in 1..256"),
    (["sdsm", "size", "--rate", "0"], "error: --rate: got '0', expected a number > 0 and <= 100"),
    (["sdsm", "size", "--rate", "nan"], "error: --rate: got 'nan', expected a number > 0 and <= 100"),
    (["sdsm", "size", "--content", "max"], "error: --content: got 'max', expected one of minimal, vehicle, full"),
    (["map", "size", "--nodes", "1"], "error: --nodes: got '1', expected an integer in 2..63"),
    (["map", "size", "--connections", "-1"], "error: --connections: got '-1', expected an integer in 0..16"),
    (["sdsm", "encode", "/nonexistent.json"], "error: /nonexistent.json: cannot read (No such file or directory)"),
])
def test_bad_input_is_one_line_and_exit_code_2(argv, message, capsys):
    code, out, err = run(argv, capsys)
    assert code == 2 and out == ""
    assert err == message + "\n"


def test_encode_rejects_out_of_range_json_naming_the_field(capsys, tmp_path, sdsm_vectors):
    code, out, _ = run(["sdsm", "decode", sdsm_vectors[0].hex(), "--json"], capsys)
    path = tmp_path / "bad.json"
    path.write_text(out.replace('"speed":2100', '"speed":9000'))
    code, out, err = run(["sdsm", "encode", str(path)], capsys)
    assert code == 2
    assert err == "error: SDSM: objects[0].detObjCommon.speed: expected an integer between 0 and 8191, but got 9000\n"


def test_sdsm_size_reports_every_content_level(capsys):
    code, out, _ = run(["sdsm", "size", "--objects", "16", "--json"], capsys)
    assert code == 0
    lines = out.strip().splitlines()
    doc = json.loads(lines[-1])
    rows = {r["content"]: r for r in doc["rows"]}
    assert set(rows) == {"minimal", "vehicle", "full"}
    assert rows["minimal"]["uper_bytes"] == 288 and rows["minimal"]["uper_bytes_per_s"] == 576.0
    assert rows["vehicle"]["uper_bytes"] == 430 and rows["full"]["uper_bytes"] == 668
    assert rows["minimal"]["bits_per_object"] == 128.0
    assert all(rows[c]["json_bytes"] > rows[c]["uper_bytes"] * 10 for c in rows)
    assert doc["paper_assumed_bytes_per_s"] == 1408 and "1609.2" in doc["not_counted"]
    assert "1609.2" in lines[0] and any(l.startswith("minimal") for l in lines)


def test_sdsm_size_one_level_and_rate(capsys):
    code, out, _ = run(["sdsm", "size", "--objects", "1", "--content", "minimal", "--rate", "10", "--json"], capsys)
    doc = json.loads(out.strip().splitlines()[-1])
    assert [r["uper_bytes"] for r in doc["rows"]] == [47]  # 3 + (224 + 128) / 8
    assert doc["rows"][0]["uper_bytes_per_s"] == 470.0


def test_bsm_and_map_size(capsys):
    code, out, _ = run(["bsm", "size", "--json"], capsys)
    doc = json.loads(out.strip().splitlines()[-1])
    assert doc["rows"][0]["uper_bytes"] == 40 and doc["rate_hz"] == 10.0
    code, out, _ = run(["map", "size", "--lanes", "32", "--nodes", "2", "--connections", "1", "--json"], capsys)
    doc = json.loads(out.strip().splitlines()[-1])
    assert 500 <= doc["rows"][0]["uper_bytes"] <= 2000


def test_help_texts(capsys):
    for argv in (["sdsm", "--help"], ["sdsm", "size", "--help"], ["map", "decode", "--help"]):
        code, out, _ = run(argv, capsys)
        assert code == 0 and "usage:" in out


def test_a_closed_pipe_ends_quietly(tmp_path):
    # `coopdrive sdsm decode FILE | head -1`: the reader leaves after one line, long before
    # the ~1 MB of JSON is written (more than a pipe buffers), so the writer meets EPIPE
    many = tmp_path / "many.hex"
    many.write_text((DATA / "sdsm-v2xhub.hex").read_text() * 100)
    command = f"{sys.executable} -m coopdrive.cli sdsm decode {many} | head -1"
    done = subprocess.run(["bash", "-c", command], capture_output=True, text=True, timeout=300)
    assert done.stdout == "{\n" and done.stderr == ""

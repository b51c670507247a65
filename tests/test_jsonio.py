"""The kit's JSON save/read helpers: a round trip, and one clear error for a missing or broken file."""
import pytest

from hsp_lib.kit.jsonio import read_json, write_json


def test_round_trip_makes_the_folder(tmp_path):
    p = write_json(tmp_path / "a" / "b.json", {"x": [1, 2.5], "s": "t"})
    assert p.read_text().endswith("\n")
    assert read_json(p, "none") == {"x": [1, 2.5], "s": "t"}


def test_missing_file_names_the_file_and_the_hint(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nope\.json: run notebook 06 first"):
        read_json(tmp_path / "nope.json", "run notebook 06 first")


def test_broken_file_is_one_value_error(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(ValueError, match=r"bad\.json: not valid JSON"):
        read_json(p, "missing")

"""dgenv.sidecar.read_sidecar: a good sidecar comes back as its dict; a missing file, bad JSON,
a wrong format and a wrong schema version each raise a ValueError naming the field and the file.
And dgenv.atomic's ``newline`` argument."""

import json

import pytest

from dgenv.atomic import atomic_open, write_text_atomic
from dgenv.sidecar import read_sidecar

FMT = "dgenv-test-sidecar"


def _write(path, obj):
    path.write_text(json.dumps(obj), encoding="utf-8")
    return path


def test_good_sidecar_round_trips(tmp_path):
    meta = {"format": FMT, "schema_version": 2, "n": 3}
    assert read_sidecar(_write(tmp_path / "ok.json", meta), FMT, 2) == meta
    assert read_sidecar(str(tmp_path / "ok.json"), FMT, 2) == meta


def test_missing_file(tmp_path):
    path = tmp_path / "nothing.json"
    with pytest.raises(ValueError, match=r"^path: .*nothing\.json does not exist"):
        read_sidecar(path, FMT, 1)


def test_bad_json(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text("{not json", encoding="utf-8")
    with pytest.raises(ValueError, match=r"^sidecar: .*broken\.json is not valid JSON"):
        read_sidecar(path, FMT, 1)


def test_bad_format(tmp_path):
    path = _write(tmp_path / "other.json", {"format": "something-else", "schema_version": 1})
    with pytest.raises(ValueError, match=r"^format: .*other\.json is not a dgenv-test-sidecar sidecar "
                                         r"\(its format is 'something-else'\)"):
        read_sidecar(path, FMT, 1)
    path = _write(tmp_path / "list.json", [FMT, 1])
    with pytest.raises(ValueError, match=r"^format: .*list\.json is not a dgenv-test-sidecar sidecar .*list"):
        read_sidecar(path, FMT, 1)
    path = _write(tmp_path / "noformat.json", {"schema_version": 1})
    with pytest.raises(ValueError, match=r"^format: .*noformat\.json .*None"):
        read_sidecar(path, FMT, 1)


def test_bad_version(tmp_path):
    path = _write(tmp_path / "old.json", {"format": FMT, "schema_version": 99})
    with pytest.raises(ValueError, match=r"^schema_version: .*old\.json has 99, this code reads 1"):
        read_sidecar(path, FMT, 1)
    path = _write(tmp_path / "nover.json", {"format": FMT})
    with pytest.raises(ValueError, match=r"^schema_version: .*nover\.json has None"):
        read_sidecar(path, FMT, 1)


def test_write_text_atomic_newline(tmp_path):
    path = tmp_path / "sub" / "t.csv"
    write_text_atomic(path, "a\nb\n", newline="")
    assert path.read_bytes() == b"a\nb\n"
    write_text_atomic(path, "c\n", newline="\r\n")
    assert path.read_bytes() == b"c\r\n"
    with pytest.raises(ValueError, match="newline"):
        with atomic_open(path, "wb", newline=""):
            pass
    assert path.read_bytes() == b"c\r\n" and [p.name for p in path.parent.iterdir()] == ["t.csv"]

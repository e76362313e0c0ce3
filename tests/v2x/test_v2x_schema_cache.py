"""The parsed ASN.1 modules: parsed once, cached on disk as data, and the cache is only
trusted when it holds what a fresh parse gives."""

from __future__ import annotations

import asn1tools
import pytest

from coopdrive.v2x import codec
from coopdrive.v2x.schema import cache_path, load_modules, module_paths, parsed_modules


@pytest.fixture(scope="module")
def fresh():
    """The modules as a parse without any cache gives them."""
    return load_modules(None)


def test_a_cache_round_trips_the_parse(tmp_path, fresh):
    path = tmp_path / "asn1-parsed-abc.literal"
    assert load_modules(path) == fresh and path.is_file()  # parsed, then written
    assert load_modules(path) == fresh  # read back


@pytest.mark.parametrize("content", ["{'key': 'asn1-parsed-abc', 'modules': {", "not python at all",
                                     "{'key': 'asn1-parsed-other', 'modules': {}}", "[1, 2]",
                                     "__import__('os').system('false')"])
def test_a_damaged_or_foreign_cache_is_parsed_again_and_rewritten(tmp_path, fresh, content):
    path = tmp_path / "asn1-parsed-abc.literal"
    path.write_text(content)
    assert load_modules(path) == fresh
    assert load_modules(path) == fresh and "'key': 'asn1-parsed-abc'" in path.read_text()


def test_an_unwritable_cache_folder_still_gives_the_modules(tmp_path, fresh):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert load_modules(blocker / "sub" / "asn1-parsed-abc.literal") == fresh


def test_the_key_follows_the_modules_and_asn1tools(tmp_path, monkeypatch):
    monkeypatch.setenv("COOPDRIVE_CACHE_DIR", str(tmp_path))
    texts = [p.read_bytes() for p in module_paths()]
    a = cache_path(texts, "0.169.0")
    assert a.parent == tmp_path
    assert cache_path(texts, "0.170.0") != a
    assert cache_path(texts[:-1] + [texts[-1] + b"-- changed"], "0.169.0") != a


def test_both_codecs_come_from_the_one_parse(fresh):
    assert parsed_modules() == fresh
    compiled = asn1tools.compile_files([str(p) for p in module_paths()], "uper")
    assert set(codec.uper().types) == set(compiled.types) == set(codec.jer().types)

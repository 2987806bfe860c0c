"""A warm start: the signed index of kernel entries (no source generation when an entry of the
same key exists) and the signed record of a parsed URDF chain (no yourdfpy when the file's
bytes are known), and how tampered, unsigned, corrupt or stale records are refused.

The kernel tests use a one-state model whose only kernel used (``model_k``) compiles in well
under a second; a new process is imitated by forgetting the loaded modules (the cache on disk
stays).
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import endoik as ek
from endoik.kernels import cache as kcache
from endoik.kernels import codegen
from endoik.kernels import source as ksource
from endoik.kernels.codegen import index_key, load_kernels, read_record, write_record
from endoik.models import urdf
from endoik.models.mounting import mount_chain
from endoik.models.spatial import Chain
from endoik.models.urdf import load_chain

q1, u1, cc = sp.symbols("q1 u1 c", real=True)


def tiny(tag: str) -> ek.Model:
    """A one-state platform, ``y = q1 + c``; the tag makes its kernel module unique."""
    return ek.Model(q=[q1], u=[u1], x=[], G=[[1]], k=[q1 + cc], params={cc: 1.0},
                    name=f"warm-{tag}")


def run_k(model: ek.Model) -> float:
    """``k`` at q1 = 2 through the compiled kernel (3.0 for :func:`tiny`)."""
    mod = load_kernels(model)
    y = np.empty(1)
    mod.model_k(np.array([2.0]), np.empty(0), model.param_values, y)
    return float(y[0])


def reset(monkeypatch: pytest.MonkeyPatch) -> None:
    """Forget the loaded modules, as a new process would (the cache on disk stays)."""
    for name, value in (("_LOADED", {}), ("_BY_MODEL", {})):
        monkeypatch.setattr(codegen, name, value)
    for name, value in (("_WARNED_FALLBACK", False), ("_FALLBACK", None)):
        monkeypatch.setattr(kcache, name, value)


@pytest.fixture
def fresh(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A new cache folder (0700) and a process that has loaded no kernels."""
    cache = tmp_path / "cache"
    cache.mkdir(mode=0o700)
    monkeypatch.setenv("ENDOIK_CACHE_DIR", str(cache))
    reset(monkeypatch)
    yield cache


def count_generation(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count the calls of ``kernel_source`` from now on (the list's length)."""
    calls: list[int] = []
    real = codegen.kernel_source

    def counted(*args: object, **kwargs: object) -> str:
        calls.append(1)
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(codegen, "kernel_source", counted)
    return calls


def forbid_generation(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*_args: object, **_kwargs: object) -> str:
        raise AssertionError("kernel_source called on a warm start")

    monkeypatch.setattr(codegen, "kernel_source", refuse)


def index_record(cache: Path) -> Path:
    (found,) = sorted(cache.glob("endoik_index_*.sig"))
    return found


def entry(cache: Path) -> Path:
    (found,) = sorted(cache.glob("endoik_kernels_*.py"))
    return found


# --- the index of kernel entries -------------------------------------------------------------
def test_a_second_load_generates_no_source(fresh: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    model = tiny("second")
    calls = count_generation(monkeypatch)
    assert run_k(model) == 3.0 and len(calls) == 1
    first = load_kernels(model).__file__
    record = read_record(index_record(fresh).stem)
    assert record["key"] == index_key(model, None)
    assert record["module"] == Path(first).stem
    reset(monkeypatch)
    forbid_generation(monkeypatch)
    assert run_k(model) == 3.0
    assert load_kernels(model).__file__ == first
    assert run_k(tiny("second").with_params(c=5.0)) == 7.0  # same structure, same entry


def _flip_payload(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[-3] ^= 0x01
    path.write_bytes(bytes(data))


def _another_module(path: Path) -> None:
    """A record pointing elsewhere, written without the key (its old HMAC kept)."""
    data = path.read_bytes()
    head = len(kcache._MAGIC) + 32
    payload = json.loads(data[head:])
    payload["module"] = "endoik_kernels_" + "0" * 16
    path.write_bytes(data[:head] + json.dumps(payload, sort_keys=True).encode())


def _signed_garbage(path: Path) -> None:
    path.write_bytes(kcache.signed(path, b"{not json"))


def _signed_other_key(path: Path) -> None:
    """A well-formed record signed by a key other than this user's."""
    data = path.read_bytes()
    payload = data[len(kcache._MAGIC) + 32:]
    mac = hmac.new(os.urandom(32), path.name.encode() + b"\0" + payload,
                   hashlib.sha256).digest()
    path.write_bytes(kcache._MAGIC + mac + payload)


def _stale_key(path: Path) -> None:
    """Validly signed, but the key inside is not the key of the file's name."""
    data = path.read_bytes()
    payload = json.loads(data[len(kcache._MAGIC) + 32:])
    payload["key"]["templates"] = "0" * 64
    path.write_bytes(kcache.signed(path, json.dumps(payload).encode()))


RECORD_FAULTS: dict[str, Callable[[Path], None]] = {
    "one byte changed": _flip_payload,
    "another module, old signature": _another_module,
    "unsigned JSON": lambda p: p.write_bytes(p.read_bytes()[len(kcache._MAGIC) + 32:]),
    "truncated": lambda p: p.write_bytes(p.read_bytes()[:20]),
    "emptied": lambda p: p.write_bytes(b""),
    "signed, not JSON": _signed_garbage,
    "signed with another key": _signed_other_key,
    "signed, stale key": _stale_key,
    "removed": lambda p: p.unlink(),
    "a folder": lambda p: (p.unlink(), p.mkdir()),
}


@pytest.mark.parametrize("fault", sorted(RECORD_FAULTS))
def test_a_bad_index_record_is_not_trusted(fault: str, fresh: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    model = tiny("record")
    assert run_k(model) == 3.0
    RECORD_FAULTS[fault](index_record(fresh))
    reset(monkeypatch)
    calls = count_generation(monkeypatch)
    assert run_k(model) == 3.0 and len(calls) == 1  # generated again
    if fault != "a folder":  # the record is written again, valid
        assert read_record(index_record(fresh).stem)["key"] == index_key(model, None)
        reset(monkeypatch)
        forbid_generation(monkeypatch)
        assert run_k(model) == 3.0


SOURCE_FAULTS: dict[str, Callable[[Path], None]] = {
    "code appended": lambda p: p.write_text(p.read_text() + "\nraise SystemExit(3)\n"),
    "replaced": lambda p: p.write_text("raise SystemExit(3)\n"),
    "not text": lambda p: p.write_bytes(b"\xff\xfe\x00garbage"),
    "removed": lambda p: p.unlink(),
}


@pytest.mark.parametrize("fault", sorted(SOURCE_FAULTS))
def test_a_changed_entry_text_is_not_trusted(fault: str, fresh: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    model = tiny("text")
    assert run_k(model) == 3.0
    path = entry(fresh)
    generated = path.read_text()
    SOURCE_FAULTS[fault](path)
    reset(monkeypatch)
    calls = count_generation(monkeypatch)
    assert run_k(model) == 3.0 and len(calls) == 1
    assert path.read_text() == generated  # rewritten from the generated source


def test_the_key_holds_everything_the_text_depends_on(fresh: Path, tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    model = tiny("key")
    monkeypatch.setenv("ENDOIK_SPECIALISE", "0")
    key = index_key(model, None)
    assert key["structure"] == model.structure_digest and len(key["structure"]) == 64
    assert model.structure_hash == model.structure_digest[:20]
    assert index_key(model, 3) != key
    other = ek.Model(q=[q1], u=[u1], x=[], G=[[1]], k=[q1 * cc], params={cc: 1.0},
                     name=model.name)
    assert index_key(other, None)["structure"] != key["structure"]
    renamed = ek.Model(q=[q1], u=[u1], x=[], G=[[1]], k=[q1 + cc], params={cc: 1.0},
                       name="warm-key-renamed")
    assert index_key(renamed, None) != key
    monkeypatch.setenv("ENDOIK_SPECIALISE", "1")
    assert index_key(model, None) != key
    monkeypatch.delenv("ENDOIK_SPECIALISE")
    assert run_k(model) == 3.0
    # an edited template: a new digest, a new key, and the source generated from the new text
    edited = tmp_path / "task_engine.py"
    edited.write_text(ksource._TASKS.read_text() + "\nEDITED = 1\n")
    monkeypatch.setattr(ksource, "_TASKS", edited)
    monkeypatch.setattr(ksource, "_TEMPLATES", (*ksource._TEMPLATES[:2], edited,
                                                *ksource._TEMPLATES[3:]))
    monkeypatch.setattr(ksource, "_TEMPLATE_DIGEST", None)
    monkeypatch.setenv("ENDOIK_SPECIALISE", "0")
    new = index_key(model, None)
    assert new["templates"] != key["templates"]
    assert {k: v for k, v in new.items() if k != "templates"} == \
        {k: v for k, v in key.items() if k != "templates"}
    reset(monkeypatch)
    calls = count_generation(monkeypatch)
    assert run_k(model) == 3.0 and len(calls) == 1
    assert "\nEDITED = 1\n" in Path(load_kernels(model).__file__).read_text()
    assert len(list(fresh.glob("endoik_index_*.sig"))) == 2


def test_records_in_a_folder_others_can_write_are_not_read(fresh: Path) -> None:
    stem = "endoik_test_" + "a" * 32
    assert write_record(stem, {"x": 1}) and read_record(stem) == {"x": 1}
    fresh.chmod(0o777)
    try:
        assert read_record(stem) is None
        assert not write_record(stem, {"x": 2})
    finally:
        fresh.chmod(0o700)
    assert read_record(stem) == {"x": 1}
    with pytest.raises(ValueError, match="not a record name"):
        read_record("../elsewhere")


# --- the record of a URDF chain -------------------------------------------------------------
ARM = """<?xml version="1.0"?>
<robot name="warm">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="tool"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.3 -0.7 1.1"/>
    <axis xyz="0 0 2"/>
    <limit lower="-1.5" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.25 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="1 1 0"/>
    <limit lower="0" upper="0.4" effort="1" velocity="1"/>
  </joint>
  <joint name="spin" type="continuous">
    <parent link="l2"/><child link="tool"/>
    <origin xyz="0.07 0.01 0.03" rpy="-2.0 0.1 3.0"/>
    <axis xyz="0.3 -0.4 1.2"/>
  </joint>
</robot>
"""


def count_reads(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count the files yourdfpy reads from now on (the list's length)."""
    calls: list[int] = []
    real = urdf.read_urdf

    def counted(path: Path) -> object:
        calls.append(1)
        return real(path)

    monkeypatch.setattr(urdf, "read_urdf", counted)
    return calls


def same_chain(a: Chain, b: Chain) -> bool:
    return (a.joints == b.joints and a.base == b.base and a.tip == b.tip
            and a.source == b.source and len(a.constants) == len(b.constants)
            and all(np.array_equal(x, y) for x, y in zip(a.constants, b.constants, strict=True)))


def urdf_records(cache: Path) -> list[Path]:
    return sorted(cache.glob("endoik_urdf_*.sig"))


def test_a_known_urdf_file_is_not_parsed_again(fresh: Path, tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "arm.urdf"
    path.write_text(ARM)
    reads = count_reads(monkeypatch)
    first = load_chain(path, tip="tool")
    assert len(reads) == 1 and len(urdf_records(fresh)) == 1
    again = load_chain(path, tip="tool")
    assert len(reads) == 1 and same_chain(first, again)
    copy = tmp_path / "copy.urdf"
    copy.write_bytes(path.read_bytes())
    moved = load_chain(copy, tip="tool")  # the same bytes elsewhere: the record, its own path
    assert len(reads) == 1 and moved.source == str(copy) and moved.joints == first.joints
    load_chain(path, tip="l2", base_link="l1")  # other links: another record
    assert len(reads) == 2 and len(urdf_records(fresh)) == 2
    # the model built from the record is the model built from the file
    uncached = mount_chain(urdf._parse(path, "tool", None), name="arm-tool")
    assert ek.models.from_urdf(path, tip="tool").structure_digest == uncached.structure_digest
    # the file changes: its record no longer applies
    path.write_text(ARM.replace('upper="0.4"', 'upper="0.5"'))
    changed = load_chain(path, tip="tool")
    assert len(reads) == 4 and changed.joints[1].limits == (0.0, 0.5)


@pytest.mark.parametrize("fault", ["garbage", "unsigned JSON", "signed, not a chain",
                                   "signed, another key inside"])
def test_a_bad_urdf_record_is_ignored(fault: str, fresh: Path, tmp_path: Path,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "arm.urdf"
    path.write_text(ARM)
    first = load_chain(path, tip="tool")
    (record,) = urdf_records(fresh)
    payload = json.loads(record.read_bytes()[len(kcache._MAGIC) + 32:])
    if fault == "garbage":
        record.write_bytes(os.urandom(200))
    elif fault == "unsigned JSON":
        payload["joints"][0][2] = [1.0, 0.0, 0.0]
        record.write_bytes(json.dumps(payload).encode())
    elif fault == "signed, not a chain":
        payload["joints"][0] = ["j1", "screw", [0, 0, 1], None, "l1"]
        record.write_bytes(kcache.signed(record, json.dumps(payload).encode()))
    else:
        payload["key"]["tip"] = "l2"
        record.write_bytes(kcache.signed(record, json.dumps(payload).encode()))
    reads = count_reads(monkeypatch)
    assert same_chain(load_chain(path, tip="tool"), first) and len(reads) == 1
    assert same_chain(load_chain(path, tip="tool"), first) and len(reads) == 1  # rewritten


def test_a_broken_urdf_file_is_never_recorded(fresh: Path, tmp_path: Path) -> None:
    path = tmp_path / "broken.urdf"
    path.write_text(ARM.replace('<joint name="spin" type="continuous">',
                                '<joint name="spin" type="planar">'))
    messages = []
    for _ in range(2):
        with pytest.raises(ek.ModelError) as info:
            load_chain(path, tip="tool")
        messages.append(str(info.value))
    assert messages[0] == messages[1] and "has type 'planar'" in messages[0]
    with pytest.raises(ek.ModelError, match="'nowhere' is not a link"):
        load_chain(path, tip="nowhere")
    assert urdf_records(fresh) == []

"""The plan of collecting a .blend's .lod files beside it (no bpy): each file once, under a
name of its own in molod_cache/, files inside the .blend's folder left where they are, a
name that holds the same bytes reused and one that holds others not overwritten."""

import os

import pytest

from molod_addon.core.collect import COLLECT_FOLDER, copy_into_place, plan_collect


def _file(path, data):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return str(path)


def test_each_file_is_copied_once_under_a_name_of_its_own(tmp_path):
    folder = tmp_path / "project"
    into = folder / COLLECT_FOLDER
    one_a = _file(tmp_path / "a" / "one.lod", b"A" * 10)
    one_b = _file(tmp_path / "b" / "one.lod", b"B" * 20)
    one_c = _file(tmp_path / "c" / "one.lod", b"A" * 10)  # the same bytes as a/one.lod
    inside = _file(folder / "deep" / "near.lod", b"N")
    missing = str(tmp_path / "gone.lod")
    plan = plan_collect([one_a, one_b, one_a, one_c, inside, missing], str(folder))
    assert plan.copies == {one_a: str(into / "one.lod"), one_b: str(into / "one-2.lod"),
                           one_c: str(into / "one-3.lod")}
    assert plan.beside == [inside] and plan.missing == [missing] and plan.reused == set()


def test_a_name_holding_the_same_bytes_is_used_and_one_holding_others_is_kept(tmp_path):
    folder = tmp_path / "project"
    into = folder / COLLECT_FOLDER
    same = _file(tmp_path / "a" / "same.lod", b"S" * 8)
    _file(into / "same.lod", b"S" * 8)  # collected before
    other = _file(tmp_path / "a" / "other.lod", b"O" * 8)
    _file(into / "other.lod", b"X" * 8)  # another file of that name: not overwritten
    plan = plan_collect([same, other], str(folder))
    assert plan.copies == {same: str(into / "same.lod"), other: str(into / "other-2.lod")}
    assert plan.reused == {str(into / "same.lod")}


def test_a_copy_that_fails_leaves_nothing_under_the_name(tmp_path):
    source = _file(tmp_path / "one.lod", b"1" * 100)
    target = tmp_path / "project" / COLLECT_FOLDER / "one.lod"
    copy_into_place(source, target)
    assert target.read_bytes() == b"1" * 100 and os.listdir(target.parent) == ["one.lod"]
    with pytest.raises(OSError):
        copy_into_place(str(tmp_path / "absent.lod"), target.with_name("absent.lod"))
    assert os.listdir(target.parent) == ["one.lod"]

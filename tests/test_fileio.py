"""Atomic file output: complete files only, and the mode of any other file (0o666 & ~umask)."""

from __future__ import annotations

import os
import stat

import pytest

from f16rl import fileio


@pytest.fixture(params=[0o022, 0o027, 0o002])
def umask(request):
    old = os.umask(request.param)
    try:
        yield request.param
    finally:
        os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_umask_is_read_without_changing_it(umask):
    assert fileio.umask() == umask
    assert fileio.umask() == umask
    assert fileio.new_file_mode() == 0o666 & ~umask


def test_atomic_writers_give_the_mode_open_gives(tmp_path, umask, hand_model):
    from f16rl.learning.qtable_io import save_qtable
    from f16rl.learning.trainer import train

    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    want = _mode(plain)
    assert want == 0o666 & ~umask
    plt = fileio.pyplot()
    written = [
        fileio.write_bytes_atomic(tmp_path / "a.bin", b"\0\1"),
        fileio.write_text_atomic(tmp_path / "sub" / "b.md", "text"),
        fileio.write_json_atomic(tmp_path / "c.json", {"a": 1}),
        fileio.save_figure(plt.figure(), tmp_path / "d.png"),
        save_qtable(tmp_path / "e.npz", train("q_delta_e", "hrl", seed=0, model=hand_model, max_samples=2000)),
    ]
    for path in written:
        assert _mode(path) == want, (path.name, oct(_mode(path)), oct(want))
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a.bin", "b.md", "c.json", "d.png", "e.npz", "plain.txt",
                                                            "sub"]  # no temp file left behind
    fd, tmp = fileio.mkstemp(tmp_path, prefix="t")
    os.close(fd)
    assert _mode(tmp) == want


def test_a_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(TypeError):
        fileio.write_bytes_atomic(tmp_path / "x.bin", "not bytes")  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_every_file_of_a_paper_run_has_the_same_mode(tiny_paper_run):
    want = fileio.new_file_mode()
    modes = {p.relative_to(tiny_paper_run.run_dir).as_posix(): _mode(p)
             for p in tiny_paper_run.run_dir.rglob("*") if p.is_file()}
    assert modes["run.mcap"] == want and {"report.md", "table7.csv", "stages.csv"} <= set(modes)
    assert {k: oct(v) for k, v in modes.items() if v != want} == {}

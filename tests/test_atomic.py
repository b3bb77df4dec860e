"""Every file aerojax writes goes through aerojax.atomic: complete or not replaced, and a full disk
is a one-line error that leaves the previous file intact."""

import errno
import json
import os

import numpy as np
import pytest
from trainings import PG_FLAGS

from aerojax import atomic, checkpoint, cli


def _full_disk_after(n, monkeypatch):
    """np.savez writes `n` files, then fails half-way like a full disk."""
    real, calls = np.savez, []

    def savez(fh, **arrays):
        calls.append(1)
        if len(calls) > n:
            fh.write(b"PK\x03\x04 half an archive")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fh, **arrays)

    monkeypatch.setattr(np, "savez", savez)


def test_a_write_replaces_the_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "x.json"
    atomic.write_text(path, "old")
    atomic.write_text(path, json.dumps({"new": 1}))
    assert json.loads(path.read_text()) == {"new": 1}
    atomic.save_npz(tmp_path / "a.npz", compressed=True, a=np.arange(3))
    atomic.save_npy(tmp_path / "b.npy", np.ones(2))
    assert np.load(tmp_path / "a.npz")["a"].tolist() == [0, 1, 2] and np.load(tmp_path / "b.npy").tolist() == [1, 1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz", "b.npy", "x.json"]
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask  # the permissions of a plain open(), not mkstemp's 0600


def test_an_error_inside_the_block_keeps_the_old_file(tmp_path):
    path = tmp_path / "x.txt"
    atomic.write_text(path, "old")
    with pytest.raises(RuntimeError):
        with atomic.replacing(path, "w") as fh:
            fh.write("new, half")
            raise RuntimeError("stop")
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["x.txt"]


def test_a_full_disk_leaves_the_previous_checkpoint_intact(tmp_path, monkeypatch):
    path = tmp_path / "state.npz"
    checkpoint.save_tree(path, {"a": np.arange(3.0)})
    before = path.read_bytes()
    _full_disk_after(0, monkeypatch)
    with pytest.raises(atomic.WriteError) as exc:
        checkpoint.save_tree(path, {"a": np.arange(4.0)})
    msg = str(exc.value)
    assert exc.value.errno == errno.ENOSPC and "\n" not in msg
    assert "state.npz" in msg and "disk is full" in msg and "unchanged" in msg, msg
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["state.npz"]
    assert checkpoint.load_tree(path, {"a": np.zeros(3)})["a"].tolist() == [0.0, 1.0, 2.0]


@pytest.mark.slow
def test_a_training_that_fills_the_disk_stops_in_one_line_with_its_last_checkpoint(tmp_path, monkeypatch, capsys):
    """The first chunk's checkpoint is written; the second one meets a full disk: exit 1, one line
    on stderr, and state.npz is the first chunk's, complete (a --resume continues from it)."""
    out = tmp_path / "run"
    _full_disk_after(1, monkeypatch)
    with pytest.raises(SystemExit) as exc:
        cli.train_main([*PG_FLAGS, "--eval-every", "0", "--checkpoint-every", "10", "--no-progress",  # 2 chunks
                        "--out", str(out)])
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if ln.startswith("error")]
    assert exc.value.code == 1 and len(err) == 1 and "state.npz" in err[0] and "disk is full" in err[0], err
    with np.load(out / "state.npz") as z:
        assert int(z["['next_chunk']"]) == 1
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]

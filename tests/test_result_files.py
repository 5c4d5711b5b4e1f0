"""Result and checkpoint files are written atomically: a failed write (a full disk) leaves
the previous file as it was, no partial file beside it, and a message naming the file."""

import errno

import h5py
import numpy as np
import pytest

from vibrobowl.errors import UserError
from vibrobowl.results import atomic_path


def test_a_full_disk_keeps_the_previous_file_and_says_so(tmp_path):
    target = tmp_path / "out.h5"
    with atomic_path(target) as tmp, h5py.File(tmp, "w") as f:
        f["x"] = np.arange(3)
    with pytest.raises(UserError, match="cannot write .*out.h5.*No space left.*unchanged"):
        with atomic_path(target) as tmp:
            with h5py.File(tmp, "w") as f:
                f["x"] = np.arange(5)
            raise OSError(errno.ENOSPC, "No space left on device")
    with h5py.File(target) as f:
        np.testing.assert_array_equal(f["x"][()], np.arange(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.h5"]


def test_a_failed_first_write_leaves_nothing(tmp_path):
    target = tmp_path / "new.checkpoint.npz"
    with pytest.raises(UserError, match="cannot write") as info:
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"partial")
            raise OSError(errno.EDQUOT, "Disk quota exceeded")
    assert "unchanged" not in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_a_folder_where_the_file_goes_is_named_as_one(tmp_path):
    target = tmp_path / "out.h5"
    target.mkdir()
    with pytest.raises(UserError, match="cannot write .*out.h5.*a folder is there") as info:
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"whole")
    assert "unchanged" not in str(info.value)
    assert [p.name for p in tmp_path.iterdir()] == ["out.h5"] and target.is_dir()

"""The verification journal (<root>/.verified): a later process does not re-read an
artifact that an earlier one wrote or verified and that has not been touched since, and
any change to its files (a flipped bit, a rewrite, a truncation) is read and caught."""

import os

import pyarrow as pa
import pytest

from wmbench.store import Store
from wmbench.store.store import JOURNAL

KEY = "0123456789abcdef0123"


def _write(root, key=KEY):
    s = Store(root)
    s.write("closedloop", key, pa.table({"x": list(range(100))}), {"a": 1})
    s.flush_journal()
    return s


def _no_reads(store, monkeypatch):
    def boom(*a, **k):
        raise AssertionError("the artifact was read again")
    monkeypatch.setattr(store, "_examine", boom)


def test_a_fresh_process_trusts_what_was_written_and_untouched(tmp_path, monkeypatch):
    _write(tmp_path)
    assert (tmp_path / JOURNAL).is_file()
    later = Store(tmp_path)
    _no_reads(later, monkeypatch)
    assert later.verify("closedloop", KEY) is None


def test_a_flipped_bit_is_read_and_caught(tmp_path):
    s = _write(tmp_path)
    p = s.ref("closedloop", KEY).path
    st = os.stat(p)
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0x01
    with open(p, "r+b") as f:  # in place: same inode, same size
        f.write(data)
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns))  # even with the mtime put back
    assert "sha256" in Store(tmp_path).verify("closedloop", KEY)


def test_a_rewritten_artifact_is_checked_again(tmp_path, monkeypatch):
    _write(tmp_path)
    s = Store(tmp_path)
    s.write("closedloop", KEY, pa.table({"x": list(range(5))}), {"a": 2})
    s.flush_journal()
    later = Store(tmp_path)
    assert later.verify("closedloop", KEY) is None  # the newest line is the one that holds
    assert later.read("closedloop", KEY).num_rows == 5


def test_a_line_whose_signature_does_not_match_is_ignored(tmp_path):
    s = _write(tmp_path)
    r = s.ref("closedloop", KEY)
    r.manifest_path.write_text(r.manifest_path.read_text().replace('"rows": 100', '"rows": 99'))
    # a journal line claiming the old signatures, and junk, change nothing
    with open(tmp_path / JOURNAL, "a") as f:
        f.write("closedloop not-a-key 1 2 3 4 5 6 7 8\n\x00\xff garbage\nclosedloop "
                f"{KEY} x y\n")
    assert "rows" in Store(tmp_path).verify("closedloop", KEY)


def test_artifacts_verify_still_reads_everything(tmp_path, monkeypatch):
    _write(tmp_path)
    later = Store(tmp_path)
    seen = []
    real = later._examine
    monkeypatch.setattr(later, "_examine", lambda r, keep=False: seen.append(r.key) or
                        real(r, keep))
    assert [v.ref.key for v in later.scan().artifacts] == [KEY]
    assert seen == [KEY]


def test_a_journal_of_mostly_old_lines_is_written_anew(tmp_path):
    s = _write(tmp_path)
    line = (tmp_path / JOURNAL).read_text()
    (tmp_path / JOURNAL).write_text(line * 3000)
    assert Store(tmp_path).verify("closedloop", KEY) is None
    assert (tmp_path / JOURNAL).read_text() == line
    del s


def test_no_store_folder_no_journal(tmp_path):
    s = Store(tmp_path / "absent")
    assert s.verify("closedloop", KEY) == "not in the store"
    s.flush_journal()
    assert not (tmp_path / "absent").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes to read-only folders")
def test_a_read_only_store_verifies_without_a_journal(tmp_path):
    _write(tmp_path)
    (tmp_path / JOURNAL).unlink()
    os.chmod(tmp_path, 0o555)
    try:
        s = Store(tmp_path)
        assert s.verify("closedloop", KEY) is None
        s.flush_journal()  # cannot write: no error
    finally:
        os.chmod(tmp_path, 0o755)

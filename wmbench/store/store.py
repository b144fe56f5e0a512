"""The artifact store: ``<root>/<kind>/<key>.parquet`` plus ``<key>.json`` manifest.

key = sha256 of the canonical JSON of (kind, resolved config, upstream artifact
keys, schema version), first 20 hex digits. The key names the *config*, so the
manifest also records the sha256 and size of the Parquet bytes, and every read
checks them: a file changed after it was written (edited, truncated, one
flipped bit) is reported as damaged, never served as a cache hit.

Writes: both files go to temporary names (``<name>.tmp-<pid>-<ns>``), then the
Parquet file is renamed over the old one and the manifest last; nothing is
unlinked first, so there is no moment at which a stored artifact is absent. An
artifact exists only once its manifest does, so a killed run leaves nothing
that reads as complete (at most a temp file, removed by :meth:`Store.clean_temp`).
A reader that races a rewrite may see the old manifest with the new Parquet
file; it re-reads both a few times before calling the artifact damaged.

Names: kinds match ``[a-z][a-z0-9_]{0,63}`` and keys ``[0-9a-f]{20}``; every
method that builds a path checks them, and nothing here uses glob patterns, so
a store path with ``*``, ``?`` or ``[`` in it is just a path.
"""

from __future__ import annotations

import builtins  # list[...] in Store's annotations below Store.list
import hashlib
import itertools
import json
import math
import os
import re
import stat
import subprocess
import tempfile
import time
import weakref
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import lru_cache
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

import wmbench
from wmbench.config import REPO_ROOT, canonical_json
from wmbench.errors import WmbenchError
from wmbench.safeio import human, loads_json

try:  # POSIX only; without it concurrent rewriters are still safe when they agree.
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

SCHEMA_VERSION = 1
KEY_LEN = 20
KEY_RE = re.compile(r"[0-9a-f]{20}")
KIND_RE = re.compile(r"[a-z][a-z0-9_]{0,63}")
PREFIX_RE = re.compile(r"[0-9a-f]{1,20}")
SHA_RE = re.compile(r"[0-9a-f]{64}")
TEMP_RE = re.compile(r"(?P<base>.+)\.tmp-(?P<pid>[0-9]+)-(?P<ns>[0-9]+)")
QUARANTINE = ".quarantine"
JOURNAL = ".verified"  # <root>/.verified: signatures of artifacts verified (Store.verify)
JOURNAL_FLUSH = 512  # pending journal lines written in one append
# A journal line: JOURNAL_TAG, kind, key, whether a contract was checked (c or -), and the
# 8 integers of both signatures. Lines of an older format (or a journal over its cap) are
# not trusted: those artifacts are verified again, under the checks of this version.
JOURNAL_TAG = "v2"
JOURNAL_MAX_BYTES = 256 << 20
MAX_MANIFEST_BYTES = 8 << 20  # a manifest is a few kB (a rank table's: tens of kB)
MANIFEST_DEPTH = 64  # nesting of a manifest's JSON (wmbench writes fewer than 10 levels)
STREAM_ABOVE = 64 << 20  # verify hashes a larger Parquet file in chunks, never whole
REPAIR_HINT = "run wmbench artifacts verify --repair"
# A reader that sees a size/sha256 mismatch re-reads manifest and data this many
# times (sleeping RETRY_SLEEP_S * attempt) before it calls the artifact damaged.
READ_RETRIES = 4
RETRY_SLEEP_S = 0.004
# An orphan Parquet file or manifest younger than this may be a write in progress
# (between its two renames); it is not reported.
ORPHAN_GRACE_S = 10.0
TEMP_MAX_AGE_S = 3600.0
SCAN_THREADS = min(8, os.cpu_count() or 1)


_LIVE: weakref.WeakValueDictionary[str, Store] = weakref.WeakValueDictionary()


def live(root: str | Path) -> Store:
    """The Store this process made last for ``root`` (its verified files remembered), or a
    new one: for readers that get artifact paths, not a store (the SQL files' $files)."""
    st = _LIVE.get(str(Path(root).absolute()))
    return st if st is not None else Store(root)


def contracts():
    """The contract registry (``wmbench.store.contract``), with the built-in kinds'
    contracts registered (``wmbench.store.contracts_builtin``, imported on first use)."""
    import wmbench.store.contract as registry
    import wmbench.store.contracts_builtin  # noqa: F401 - registers the built-in kinds

    return registry


def default_root() -> Path:
    """$WMBENCH_STORE if set, else ./artifacts."""
    from wmbench import environment

    return Path(environment.get(environment.STORE) or "artifacts")


def artifact_key(kind: str, config: Any, inputs: dict[str, str] | None = None) -> str:
    payload = {"kind": kind, "config": config, "inputs": inputs or {}, "schema": SCHEMA_VERSION}
    return hashlib.sha256(canonical_json(payload).encode()).hexdigest()[:KEY_LEN]


def check_kind(kind: Any) -> str:
    """``kind`` if it is a valid kind name, else WmbenchError."""
    if not isinstance(kind, str) or not KIND_RE.fullmatch(kind):
        raise WmbenchError(f"bad artifact kind {_quote(kind)}: kinds are lower-case letters, "
                           "digits and _ (e.g. closedloop)")
    return kind


def check_key(key: Any) -> str:
    """``key`` if it is a valid artifact key (20 hex digits), else WmbenchError."""
    if not isinstance(key, str) or not KEY_RE.fullmatch(key):
        raise WmbenchError(f"bad artifact key {_quote(key)}: keys are {KEY_LEN} hex digits")
    return key


@dataclass(frozen=True)
class Encoded:
    """An artifact's table as the Parquet bytes the store writes (``encode``), with what
    its manifest records. Workers encode what they computed, so the process that writes
    the store only writes bytes."""

    data: bytes
    rows: int
    columns: list[str]


def encode(table: pa.Table, key: str) -> Encoded:
    """The Parquet bytes of ``table`` as artifact ``key`` (an ``artifact`` column added
    when missing; page checksums on). Deterministic: the same table, the same bytes."""
    if "artifact" not in table.column_names:
        table = table.append_column("artifact", pa.array([key] * table.num_rows, pa.string()))
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, write_page_checksum=True)
    return Encoded(sink.getvalue().to_pybytes(), table.num_rows, table.column_names)


class DamagedArtifact(WmbenchError):
    """A stored artifact failed verification (see :meth:`Store.verify`); it is never used."""

    def __init__(self, kind: str, key: str, reason: str):
        self.kind, self.key, self.reason = kind, key, reason
        super().__init__(f"artifact {kind}/{key} is corrupted ({reason}); repair: "
                         "wmbench artifacts verify --repair, or rerun the command that made it "
                         "with --force")


@lru_cache(maxsize=1)
def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "HEAD"],
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


@lru_cache(maxsize=1)
def _duckdb_version() -> str:
    """From the installed package's metadata: a writer that does not query need not
    import DuckDB (about 40 ms of a small command's imports)."""
    import sys

    if "duckdb" in sys.modules:
        return sys.modules["duckdb"].__version__
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("duckdb")
    except PackageNotFoundError:
        import duckdb

        return duckdb.__version__


def _library_versions() -> dict[str, str]:
    import numpy

    versions = {"numpy": numpy.__version__, "pyarrow": pa.__version__,
                "duckdb": _duckdb_version()}
    import sys

    if "torch" in sys.modules:
        versions["torch"] = sys.modules["torch"].__version__
    return versions


@dataclass(frozen=True)
class ArtifactRef:
    kind: str
    key: str
    path: Path
    manifest_path: Path


@dataclass(frozen=True)
class Problem:
    """Something in the store that is not a valid artifact.

    ``key`` is the file stem (it may not be a valid key); ``files`` are the files
    involved, all inside ``<root>/<kind>/``.
    """

    kind: str
    key: str  # "" for a problem of the kind folder itself (unreadable, a symbolic link)
    reason: str
    files: tuple[Path, ...]
    hint: str = REPAIR_HINT

    @property
    def name(self) -> str:
        return f"{self.kind}/{self.key}"

    def warning(self) -> str:
        what = f"damaged artifact {self.name}" if self.key else f"folder {self.name}"
        return f"warning: skipping {what} ({self.reason}); {self.hint}"


UNHASHED = "its config and inputs do not hash to its key (the manifest was edited)"
FOLDER_HINT = "nothing in it is read, written or removed; fix or remove it by hand"


@dataclass(frozen=True)
class Verified:
    """A verified artifact: its files, manifest and Arrow schema (None when not deep-checked)."""

    ref: ArtifactRef
    manifest: dict[str, Any]
    schema: pa.Schema | None = None
    sig: tuple | None = None  # both files' signatures when checked (see changed())

    def changed(self) -> bool:
        """The files are not the ones checked (any write, rename or chmod since)."""
        return self.sig is None or _signature(self.ref) != self.sig


@dataclass(frozen=True)
class Scan:
    artifacts: list[Verified]
    problems: list[Problem]


class Store:
    """A directory of artifacts. Cheap to construct; nothing is created until written.

    Nothing under the root is followed out of it: a kind folder, ``.quarantine`` or
    ``.verified`` that is a symbolic link (or not a folder / regular file) is reported and
    left alone, and artifact files are opened relative to their folder's descriptor with
    O_NOFOLLOW, so no store operation reads, writes, moves or deletes a byte elsewhere.
    """

    def __init__(self, root: str | Path | None = None):
        if root is not None and not str(root).strip():
            raise WmbenchError("the store path is empty: give --store PATH (or unset "
                               "$WMBENCH_STORE for ./artifacts)")
        self.root = Path(root) if root is not None else default_root()
        # (kind, key) -> (file signatures, contract checked) at the last successful
        # verify: a file that has not been touched since (same inode, size, mtime and
        # ctime) is not re-hashed by verify() in this process. read() always hashes.
        self._verified: dict[tuple[str, str], tuple] = {}
        # The same memo across processes: <root>/.verified, one line per verify that
        # passed (kind, key, both signatures), read once, appended to (see verify()).
        self._journal_read = False
        self._journal_new: list[str] = []
        self._journal_atexit = False  # flush_journal registered to run at exit
        self._refs: dict[tuple[str, str], ArtifactRef] = {}
        self._upstream: dict[tuple[str, str], dict[str, Any] | None] = {}
        try:  # the store a command works with, for readers that only have paths (live())
            _LIVE[str(self.root.absolute())] = self
        except (OSError, ValueError):
            pass

    # -- addressing -------------------------------------------------------------
    def ref(self, kind: str, key: str) -> ArtifactRef:
        r = self._refs.get((kind, key))
        if r is None:
            d = self.root / check_kind(kind)
            check_key(key)
            r = ArtifactRef(kind, key, d / f"{key}.parquet", d / f"{key}.json")
            if len(self._refs) < 1_000_000:
                self._refs[(kind, key)] = r
        return r

    def exists(self, kind: str, key: str) -> bool:
        """Both files are present as regular files (cheap; says nothing about integrity:
        see :meth:`check`). An unreadable folder is 'not present', never an exception."""
        r = self.ref(kind, key)
        return _is_regular(r.path) and _is_regular(r.manifest_path)

    def require_store(self) -> None:
        """WmbenchError unless the root may be cleaned: missing, empty, or holding a store
        marker (``.verified``, ``.quarantine``, or a kind folder with a manifest in it).
        Commands that remove or move files call it, so ``--store .`` in a project folder
        (or an empty ``--store ''``) removes nothing of the user's."""
        try:
            st = os.stat(self.root)
        except FileNotFoundError:
            return
        except OSError as e:
            raise WmbenchError(f"cannot read store {self.root}: {_oserr(e)}") from None
        if not stat.S_ISDIR(st.st_mode):
            raise WmbenchError(f"store {self.root} is not a folder")
        try:
            names = os.listdir(self.root)
        except OSError as e:
            raise WmbenchError(f"cannot read store {self.root}: {_oserr(e)}") from None
        if not names or JOURNAL in names or QUARANTINE in names:
            return
        for n in names:
            if not KIND_RE.fullmatch(n) or not _is_dir(self.root / n):
                continue
            try:
                with os.scandir(self.root / n) as it:
                    if any(e.name.endswith(".json") and KEY_RE.fullmatch(e.name[:-5])
                           for e in it):
                        return
            except OSError:
                continue
        raise WmbenchError(f"{self.root.absolute()} does not look like a wmbench store (no "
                           "artifact, no .verified, no .quarantine); nothing was removed. "
                           "Give the store's folder with --store PATH")

    # -- verification -------------------------------------------------------------
    def _examine(self, r: ArtifactRef, keep: bool = False) -> _Exam:
        """The manifest, data (if keep), footer metadata and whether a contract applied, or
        the reason the artifact is damaged.

        Manifest and Parquet file are opened together under a shared lock on the kind
        folder (writers rename under an exclusive one), so they are one consistent pair.
        A size or sha256 mismatch is still re-read a few times, for writers that could
        not lock (another file system, an older wmbench). The Parquet file's size is
        compared with the manifest's before a byte of it is read, and a file larger than
        STREAM_ABOVE is hashed in chunks unless ``keep``: memory stays bounded by what an
        honest artifact holds. The bytes are always hashed; the kind's contract is checked
        again only when no earlier check of these very files (same signatures, so the
        same manifest, and the same bytes: their hash matched) passed it.
        """
        if not self._journal_read:
            self._read_journal()
        sig = _signature(r)
        known = self._verified.get((r.kind, r.key))
        trusted = sig is not None and known is not None and known[0] == sig and known[1]
        for attempt in range(READ_RETRIES + 1):
            raw, fd, err = _read_pair(r)
            try:
                if raw is None:
                    return _Exam(reason=err)
                man, reason = parse_manifest(raw, r.kind, r.key)
                if man is None:
                    return _Exam(reason=reason)
                if fd is None:
                    return _Exam(man, reason=err)
                size = os.fstat(fd).st_size
                if size != man["bytes"]:
                    reason = f"size {size} bytes, manifest says {man['bytes']}"
                else:
                    digest, data = _hash_fd(fd, size, keep or size <= STREAM_ABOVE)
                    if digest != man["sha256"]:
                        reason = "sha256 mismatch: the Parquet file changed after it was written"
                    else:
                        ex = self._deep(r, man, fd, data, keep, trusted and attempt == 0)
                        ex.sig = sig if attempt == 0 and _signature(r) == sig else None
                        return ex
            except OSError as e:
                return _Exam(reason=f"Parquet file unreadable: {_oserr(e)}")
            finally:
                if fd is not None:
                    os.close(fd)
            if attempt < READ_RETRIES:
                time.sleep(RETRY_SLEEP_S * (attempt + 1))
        return _Exam(man, reason=reason)

    def _deep(self, r: ArtifactRef, man: dict[str, Any], fd: int, data: bytes | None,
              keep: bool, trusted: bool) -> _Exam:
        """Footer, row count and (unless ``trusted``) the kind's contract of bytes whose
        hash matched."""
        import io

        src = pa.BufferReader(data) if data is not None else pa.PythonFile(
            io.FileIO(os.dup(fd), "rb"))
        try:
            pf = pq.ParquetFile(src, page_checksum_verification=True)
            meta = pf.metadata
        except (pa.ArrowException, OSError) as e:
            return _Exam(man, reason=f"Parquet unreadable: {_short(e)}")
        if meta.num_rows != man["rows"]:
            return _Exam(man, meta=meta, reason=f"{meta.num_rows} rows, manifest says "
                                                f"{man['rows']}")
        if trusted:
            return _Exam(man, data if keep else None, meta, True, None, trusted=True)
        reason, contracted = self._contract(r, man, pf)
        return _Exam(man, data if keep else None, meta, contracted, reason)

    def _contract(self, r: ArtifactRef, man: dict[str, Any], pf: pq.ParquetFile
                  ) -> tuple[str | None, bool]:
        """(why the artifact breaks its kind's contract or None, whether one applied)."""
        from wmbench.store.contract import (
            ContractError,
            check_rows,
            check_schema,
            check_table,
            columns_to_read,
        )

        entry = contracts().contract_fn(r.kind)
        if entry is None:
            return None, False
        key_kind, fn = entry
        meta = pf.metadata
        try:
            if artifact_key(key_kind, man.get("config"), man.get("inputs") or {}) != r.key:
                cfg = man.get("config")
                if isinstance(cfg, dict) and "protocol" in cfg:
                    return UNHASHED, True  # a unit's config, edited
                # not the artifact of the unit this key names (a table a Store user wrote
                # under a key of their own, one of an older wmbench): it promises nothing
                # more, and is never a cache hit (verify(require_contract=True))
                return None, False
            c = fn(man, self._upstream_manifest)
            if c is None:
                return None, False
            why = check_schema(c, pf.schema_arrow) or check_rows(c, meta.num_rows)
            if why is None:
                unproved, need = columns_to_read(c, meta)
                if need:
                    why = check_table(c, pf.read(columns=need, use_threads=False), unproved)
        except ContractError as e:
            return f"its manifest is not what a {r.kind} unit writes ({e})", True
        except (pa.ArrowException, OSError) as e:
            return f"Parquet unreadable: {_short(e)}", True
        except Exception as e:  # noqa: BLE001 - a hostile manifest must not break a check
            return f"cannot check its contract ({type(e).__name__}: {_short(e)})", True
        return (None if why is None else f"breaks its kind's contract: {why}"), True

    def _upstream_manifest(self, kind: str, key: str) -> dict[str, Any] | None:
        """An upstream artifact's manifest, if present and honest (its config hashes to its
        key); None when it is not in the store. ContractError when it was edited."""
        from wmbench.store.contract import ContractError

        if (kind, key) not in self._upstream:
            man = None
            if KIND_RE.fullmatch(kind) and isinstance(key, str) and KEY_RE.fullmatch(key):
                try:
                    raw = _read_manifest_file(self.ref(kind, key).manifest_path)
                except OSError:
                    raw = None
                if raw is not None:
                    man, _ = parse_manifest(raw, kind, key)
                    if man is None or artifact_key(kind, man.get("config"),
                                                   man.get("inputs") or {}) != key:
                        man = {}
            self._upstream[(kind, key)] = man
        man = self._upstream[(kind, key)]
        if man == {}:
            raise ContractError(f"its {kind} input {key} has an edited manifest")
        return man

    def verify(self, kind: str, key: str, *, require_contract: bool = False) -> str | None:
        """None when the artifact is intact, else a short reason.

        Intact: the manifest is a JSON object naming this kind and key, with the
        sha256, size and row count of the Parquet file, which matches all three; and the
        table keeps its kind's contract (``wmbench.store.contract``): a config that hashes
        to the key, the kind's columns and types, one row per run the unit covers, the
        ``artifact`` column equal to the key. ``require_contract`` (the planner, for a
        unit's key): an artifact of a kind that has a contract must be under it (a
        manifest rewritten into a table without a unit config is damage, not a cache hit).

        An artifact whose two files have not been touched since it last passed (same
        inode, size, mtime and ctime: any write, rename or chmod changes the ctime,
        which no program can set back) is not read again: the signatures of passed
        checks are kept in memory and in ``<root>/.verified``, so a later process (a
        warm ``study run``, the report) trusts what an earlier one checked. The bytes a
        read parses are still always hashed (:meth:`read`), and ``wmbench artifacts
        verify`` (:meth:`scan`) always reads everything.
        """
        r = self.ref(kind, key)
        sig = _signature(r)
        if sig is not None:
            if not self._journal_read:
                self._read_journal()
            known = self._verified.get((kind, key))
            if known is not None and known[0] == sig and (known[1] or not require_contract
                                                          or not self._has_contract(kind)):
                return None
        ex = self._examine(r)
        reason = ex.reason
        if reason is None and require_contract and not ex.contracted \
                and self._has_contract(kind):
            reason = UNHASHED
        self._remember(r, ex)
        return reason

    def _remember(self, r: ArtifactRef, ex: _Exam) -> None:
        """A pass of files that did not change while checked goes into the journal."""
        if ex.reason is None and ex.sig is not None and not ex.trusted:
            self._verified[(r.kind, r.key)] = (ex.sig, ex.contracted)
            self._journal_add(r.kind, r.key, ex.sig, ex.contracted)

    @staticmethod
    def _has_contract(kind: str) -> bool:
        return contracts().contract_fn(kind) is not None

    def _forget(self, r: ArtifactRef) -> None:
        """A read found damage that a remembered verify did not (a change below the file
        system): this process verifies it again. (The journal is not written here: reading
        commands write nothing; a rerun with --force or ``verify --repair`` fixes it.)"""
        self._verified.pop((r.kind, r.key), None)

    # -- the verification journal (<root>/.verified) --------------------------------
    def _read_journal(self) -> None:
        """Load the signatures of earlier passed checks (a malformed line is skipped: the
        journal is only ever a reason not to re-read an artifact that has not changed).
        Read only from a regular file inside the root (never through a symbolic link,
        never from a FIFO), at most JOURNAL_MAX_BYTES."""
        self._journal_read = True
        try:
            raw = _read_regular(self.root / JOURNAL, JOURNAL_MAX_BYTES)
        except OSError:
            return
        if raw is None:
            return
        lines = raw.decode("ascii", errors="replace").splitlines()
        known: dict[tuple[str, str], tuple] = {}
        for line in lines:  # a later line (a rewritten artifact checked again) wins
            parts = line.split(" ")
            if len(parts) != 12 or parts[0] != JOURNAL_TAG or not KIND_RE.fullmatch(
                    parts[1]) or not KEY_RE.fullmatch(parts[2]) or parts[3] not in "c-":
                continue
            try:
                n = [int(v) for v in parts[4:]]
            except ValueError:
                continue
            known[(parts[1], parts[2])] = ((tuple(n[:4]), tuple(n[4:])), parts[3] == "c")
        known.update(self._verified)
        self._verified = known
        if len(lines) > 2 * len(known) + 1000:  # mostly superseded lines: write it anew
            body = "".join(_journal_line(k, key, sig, c) + "\n"
                           for (k, key), (sig, c) in known.items())
            tmp = self.root / (JOURNAL + _temp_suffix())
            try:
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW, 0o644)
                try:
                    os.write(fd, body.encode("ascii"))
                finally:
                    os.close(fd)
                os.replace(tmp, self.root / JOURNAL)  # replaces a link itself, never its target
            except OSError:
                try:
                    tmp.unlink(missing_ok=True)
                except OSError:
                    pass

    def _journal_add(self, kind: str, key: str, sig: tuple, contracted: bool) -> None:
        if not self._journal_atexit:
            import atexit

            atexit.register(self.flush_journal)
            self._journal_atexit = True
        self._journal_new.append(_journal_line(kind, key, sig, contracted))
        if len(self._journal_new) >= JOURNAL_FLUSH:
            self.flush_journal()

    def flush_journal(self) -> None:
        """Append the signatures verified since the last flush to ``<root>/.verified``
        (one write in append mode; nothing when the store folder does not exist, and
        nothing when ``.verified`` is not a regular file: a symbolic link, a FIFO)."""
        lines, self._journal_new = self._journal_new, []
        if not lines or not _is_dir(self.root):
            return
        try:
            fd = os.open(self.root / JOURNAL, os.O_WRONLY | os.O_APPEND | os.O_CREAT
                         | _NOFOLLOW | _NONBLOCK, 0o644)
        except OSError:
            return  # a read-only store, a link, a FIFO without reader: verify again later
        try:
            if stat.S_ISREG(os.fstat(fd).st_mode):
                os.write(fd, ("\n".join(lines) + "\n").encode("ascii"))
        except OSError:
            pass
        finally:
            os.close(fd)

    def check(self, kind: str, key: str) -> None:
        """Verify one artifact (see :meth:`verify`); DamagedArtifact if it fails."""
        r = self.ref(kind, key)
        self._require(r, self._examine(r).reason)

    def _require(self, r: ArtifactRef, reason: str | None) -> None:
        if reason == "not in the store":
            raise WmbenchError(f"artifact {r.kind}/{r.key} not found in {self.root}")
        if reason is not None:
            self._forget(r)
            raise DamagedArtifact(r.kind, r.key, reason)

    # -- reading ----------------------------------------------------------------
    def manifest(self, kind: str, key: str) -> dict[str, Any]:
        """The manifest, checked for shape (not against the data: see :meth:`check`)."""
        r = self.ref(kind, key)
        try:
            raw = _read_manifest_file(r.manifest_path)
        except FileNotFoundError:
            raise WmbenchError(f"artifact {kind}/{key} not found in {self.root}") from None
        except OSError as e:
            raise DamagedArtifact(kind, key, f"manifest unreadable: {_oserr(e)}") from None
        if raw is None:
            raise DamagedArtifact(kind, key, "manifest is not a regular file")
        man, reason = parse_manifest(raw, kind, key)
        if man is None:
            raise DamagedArtifact(kind, key, reason or "bad manifest")
        return man

    def read(self, kind: str, key: str, columns: list[str] | None = None) -> pa.Table:
        """The verified table (the bytes parsed are the bytes hashed)."""
        r = self.ref(kind, key)
        if not self.exists(kind, key):
            raise WmbenchError(f"artifact {kind}/{key} not found in {self.root}")
        ex = self._examine(r, keep=True)
        self._require(r, ex.reason)
        assert ex.data is not None and ex.meta is not None  # _require raised unless both read
        if ex.sig is not None and not ex.trusted:  # in memory only: reads write nothing
            self._verified[(kind, key)] = (ex.sig, ex.contracted)
        if columns is not None:
            have = set(ex.meta.schema.to_arrow_schema().names)
            missing = [c for c in columns if c not in have]
            if missing:
                raise WmbenchError(f"artifact {kind}/{key} has no column(s) "
                                   f"{', '.join(missing)}")
        try:  # ParquetFile, not read_table: that imports pyarrow.dataset (0.1-0.25 s)
            return pq.ParquetFile(pa.BufferReader(ex.data), metadata=ex.meta,
                                  page_checksum_verification=True).read(columns=columns)
        except (pa.ArrowException, OSError) as e:
            self._forget(r)
            raise DamagedArtifact(kind, key, f"Parquet unreadable: {_short(e)}") from None

    def read_many(self, refs: Iterable[tuple[str, str]]) -> list[pa.Table]:
        """:meth:`read` of each (kind, key), on a few threads (hashing releases the GIL)."""
        return _pmap(lambda kk: self.read(*kk), list(refs))

    # -- writing ----------------------------------------------------------------
    def write(self, kind: str, key: str, table: pa.Table | Encoded, config: Any,
              inputs: dict[str, str] | None = None, wall_s: float | None = None,
              extra: dict[str, Any] | None = None) -> ArtifactRef:
        """Atomically write (or replace) an artifact. Adds an ``artifact`` key column.
        ``table`` may come encoded already (``encode(table, key)``: the same bytes).

        A table that breaks its kind's contract is refused before anything is written
        (a bug of the code that made it: the next verify would call it damaged)."""
        r = self.ref(kind, key)
        enc = table if isinstance(table, Encoded) else encode(table, key)
        data = enc.data
        manifest = {
            "schema": SCHEMA_VERSION, "config": config,
            "inputs": inputs or {}, "wmbench_version": wmbench.__version__,
            "libraries": _library_versions(), "git_commit": _git_commit(),
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
            "wall_s": None if wall_s is None else round(float(wall_s), 4),
            "columns": enc.columns, **(extra or {}),
            # what verification checks; ``extra`` cannot override it
            "kind": kind, "key": key, "rows": enc.rows,
            "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data),
        }
        text = json.dumps(manifest, sort_keys=True, default=str)  # one line: C encoder
        contracted = False
        if self._has_contract(kind):
            why, contracted = self._contract(r, json.loads(text),
                                             pq.ParquetFile(pa.BufferReader(data)))
            if why == UNHASHED:  # a key of the caller's own: no unit's promise to keep
                contracted = False
            elif why is not None:
                raise WmbenchError(f"internal error: artifact {kind}/{key} {why}; nothing "
                                   "was written")
        suffix = _temp_suffix()
        tmp_pq = r.path.with_name(r.path.name + suffix)
        tmp_js = r.manifest_path.with_name(r.manifest_path.name + suffix)
        try:
            try:  # a real folder inside the root (a symbolic link is never written through)
                dfd = _kind_dir_fd(r.path.parent, create=True)
            except OSError as e:
                raise WmbenchError(f"cannot write artifact {kind}/{key} in {self.root}: "
                                   f"{_dir_error(r.path.parent, e)}") from None
            try:
                _write_new(dfd, tmp_pq.name, data)
                _write_new(dfd, tmp_js.name, text.encode("utf-8"))
                # Parquet first, manifest last, nothing unlinked: the old pair stays
                # readable until the new one replaces it. Readers open pairs under a shared
                # lock (see _read_pair), so with the lock no reader sees one file of each.
                with _flocked(dfd):
                    os.replace(tmp_pq, r.path)
                    os.replace(tmp_js, r.manifest_path)
                    sig = _signature(r)  # the pair just written: verified by construction
            finally:
                os.close(dfd)
        except OSError as e:
            raise WmbenchError(f"cannot write artifact {kind}/{key} in {self.root}: "
                               f"{_oserr(e)}") from None
        finally:
            for t in (tmp_pq, tmp_js):
                try:
                    t.unlink()
                except OSError:
                    pass
        if sig is not None:
            self._verified[(kind, key)] = (sig, contracted)
            self._journal_add(kind, key, sig, contracted)
        return r

    def check_writable(self, kinds: Iterable[str] = ()) -> None:
        """WmbenchError (one line) unless artifacts can be written under the root.

        Call it before any computation. Creates nothing: it checks the nearest
        existing folder on the way to the root (and to ``<root>/<kind>`` for
        ``kinds``), and when the root exists, creates and drops an unnamed
        temporary file in it. A kind folder that is a symbolic link is refused.
        """
        targets = [self.root, *(self.root / check_kind(k) for k in kinds)]
        for target in targets:
            if target != self.root and os.path.islink(target):
                raise WmbenchError(f"cannot write to store {self.root}: {target} is a "
                                   "symbolic link (not followed out of the store)")
            p = target
            while not (p.exists() or p.is_symlink()) and p.parent != p:
                p = p.parent
            if not p.is_dir():
                raise WmbenchError(f"cannot write to store {self.root}: {p} is not a folder")
            if not os.access(p, os.W_OK | os.X_OK):
                raise WmbenchError(f"cannot write to store {self.root}: {p} is not writable")
            if p == target:
                try:
                    with tempfile.TemporaryFile(dir=p):
                        pass
                except OSError as e:
                    raise WmbenchError(f"cannot write to store {self.root}: "
                                       f"{_oserr(e)}") from None

    # -- listing ----------------------------------------------------------------
    def _kind_dirs(self, kind: str | None = None,
                   problems: list[Problem] | None = None) -> list[Path]:
        """The kind folders (real folders only: a symbolic link, or a file, with a kind's
        name is reported to ``problems`` and never followed)."""
        def ok(d: Path) -> bool:
            try:
                st = os.lstat(d)
            except FileNotFoundError:
                return False
            except OSError as e:
                _note(problems, d.name, f"folder unreadable: {_oserr(e)}")
                return False
            if stat.S_ISLNK(st.st_mode):
                _note(problems, d.name, "the folder is a symbolic link (not followed out of "
                                        "the store)")
                return False
            return stat.S_ISDIR(st.st_mode)

        if kind is not None:
            d = self.root / check_kind(kind)
            return [d] if ok(d) else []
        if not self.root.exists():
            return []
        if not self.root.is_dir():
            raise WmbenchError(f"store {self.root} is not a folder")
        try:
            names = sorted(os.listdir(self.root))
        except OSError as e:
            raise WmbenchError(f"cannot read store {self.root}: {_oserr(e)}") from None
        return [self.root / n for n in names if KIND_RE.fullmatch(n) and ok(self.root / n)]

    def kinds(self) -> list[str]:
        """Kinds with at least one Parquet file."""
        return [d.name for d in self._kind_dirs()
                if any(f.name.endswith(".parquet") for f in _entries(d, strict=False))]

    def scan(self, kind: str | None = None, *, verify: bool = True) -> Scan:
        """Every artifact, sorted into valid ones and problems.

        ``verify=True`` checks each artifact as :meth:`verify` does (reads every
        byte); ``verify=False`` only parses the manifests. Temporary files are
        skipped (see :meth:`clean_temp`), and so are orphan files younger than
        ORPHAN_GRACE_S (a write between its two renames). A kind folder that cannot be
        read, or is a symbolic link, is a problem (with no files: nothing to repair).
        """
        good: list[Verified] = []
        bad: list[Problem] = []
        pairs: list[ArtifactRef] = []
        now = time.time()
        for d in self._kind_dirs(kind, bad):
            k = d.name
            groups: dict[str, dict[str, Path]] = {}
            odd: dict[str, Path] = {}
            try:
                entries = _entries(d, files_only=False)
            except OSError as e:
                bad.append(Problem(k, "", f"folder unreadable: {_oserr(e)}", (),
                                   FOLDER_HINT))
                continue
            for f in entries:
                name = f.name
                if TEMP_RE.fullmatch(name):
                    continue
                stem, dot, ext = name.rpartition(".")
                if not dot or ext not in ("parquet", "json"):
                    continue
                if not KEY_RE.fullmatch(stem):
                    bad.append(Problem(k, stem, "file name is not an artifact key", (f,)))
                    continue
                groups.setdefault(stem, {})[ext] = f
                if not _is_regular(f):
                    odd[stem] = f
            for key in sorted(groups):
                r = self.ref(k, key)
                files = groups[key]
                if key in odd:
                    bad.append(Problem(k, key, f"{odd[key].name} is not a regular file",
                                       tuple(files.values())))
                    continue
                if len(files) == 1:
                    (only,) = files.values()
                    # A write in progress renames Parquet then manifest: look again.
                    time.sleep(0.002)
                    if _is_regular(r.path) and _is_regular(r.manifest_path):
                        files = {"parquet": r.path, "json": r.manifest_path}
                    elif not only.exists() or now - _mtime(only) < ORPHAN_GRACE_S:
                        continue
                    else:
                        reason = ("Parquet file without manifest" if "parquet" in files
                                  else "manifest without Parquet file")
                        bad.append(Problem(k, key, reason, (only,)))
                        continue
                pairs.append(r)
        # hashlib and file reads release the GIL: verify on a few threads.
        results = _pmap(self._check_one if verify else _shallow_one, pairs)
        for r, (man, meta, reason, ex) in zip(pairs, results, strict=True):
            if reason is None:
                schema = meta.schema.to_arrow_schema() if meta is not None else None
                good.append(Verified(r, man, schema, ex.sig if ex is not None else None))
            elif reason != "not in the store":
                bad.append(Problem(r.kind, r.key, reason, tuple(
                    p for p in (r.path, r.manifest_path) if p.exists())))
        good.sort(key=lambda v: (str(v.manifest.get("created")), v.ref.kind, v.ref.key))
        return Scan(good, bad)

    def _check_one(self, r: ArtifactRef):
        ex = self._examine(r)
        return ex.man, ex.meta, ex.reason, ex


    def list(self, kind: str | None = None, *, verify: bool = True) -> list[dict[str, Any]]:
        """Manifests of the valid artifacts, oldest first (damaged ones: :meth:`problems`)."""
        return [v.manifest for v in self.scan(kind, verify=verify).artifacts]

    def problems(self, kind: str | None = None) -> builtins.list[Problem]:
        """Damaged artifacts and orphan files (see :meth:`scan`)."""
        return self.scan(kind).problems

    def find(self, key_prefix: str) -> tuple[str, str]:
        """Resolve a (possibly shortened) key to (kind, key), across all kinds.

        Goes by file names; the artifact found may still be damaged (:meth:`check`).
        """
        if not isinstance(key_prefix, str) or not PREFIX_RE.fullmatch(key_prefix):
            raise WmbenchError(f"bad artifact key {_quote(key_prefix)}: keys are "
                               f"{KEY_LEN} hex digits (a unique prefix works)")
        hits: set[tuple[str, str]] = set()
        for d in self._kind_dirs():
            for f in _listing(d):
                stem, dot, ext = f.name.rpartition(".")
                if dot and ext in ("json", "parquet") and KEY_RE.fullmatch(stem) \
                        and stem.startswith(key_prefix):
                    hits.add((d.name, stem))
        if not hits:
            raise WmbenchError(f"no artifact with key {key_prefix!r} in {self.root}")
        keys = {key for _, key in hits}
        if len(keys) > 1:
            raise WmbenchError(f"key prefix {key_prefix!r} is ambiguous ({len(keys)} matches)")
        # Companion tables share a key (e.g. replay + replay_steps); prefer the main one.
        kind = sorted({k for k, _ in hits}, key=lambda k: (k.endswith("_steps"), k))[0]
        return kind, keys.pop()

    # -- upkeep -------------------------------------------------------------------
    def clean_temp(self, max_age_s: float = TEMP_MAX_AGE_S) -> builtins.list[Path]:
        """Remove temp files of killed writes: writer PID gone, or older than ``max_age_s``.

        Returns the files removed; files it cannot remove (read-only store) are left.
        """
        removed = []
        for f in self.stale_temp(max_age_s):
            try:
                f.unlink()  # a temp name that is a link: the link goes, never its target
                removed.append(f)
            except OSError:
                pass
        return removed

    def stale_temp(self, max_age_s: float = TEMP_MAX_AGE_S) -> builtins.list[Path]:
        """The temp files :meth:`clean_temp` would remove (nothing is removed). Only in a
        folder that is a store (:meth:`require_store`), never through a symbolic link."""
        if isinstance(max_age_s, bool) or not isinstance(max_age_s, int | float) or \
                not math.isfinite(max_age_s) or max_age_s < 0:
            raise WmbenchError(f"--max-age must be a number of seconds >= 0, got {max_age_s}")
        self.require_store()
        out = []
        now = time.time()
        for d in self._kind_dirs():
            for f in _listing(d, files_only=False):
                m = TEMP_RE.fullmatch(f.name)
                if not m:
                    continue
                pid = int(m["pid"]) if len(m["pid"]) < 12 else 0
                if _pid_alive(pid) and now - _mtime(f) <= max_age_s:
                    continue
                out.append(f)
        return out

    def remove_empty_kind_dirs(self) -> builtins.list[Path]:
        """Remove the empty folders of known kinds (``rm --all``); a folder of another name
        (the user's ``build``, ``notes``) is never touched, nor a symbolic link."""
        known = set(contracts().registered_kinds())
        out = []
        for d in self._kind_dirs():
            if d.name in known:
                try:
                    d.rmdir()  # only when empty
                    out.append(d)
                except OSError:
                    pass
        return out

    def remove(self, kind: str, key: str) -> builtins.list[Path]:
        """Delete one artifact: manifest and Parquet file together, never one of them.

        Under the kind folder's exclusive lock (the one writers rename under and readers
        open pairs under), the manifest and then the Parquet file are renamed to temp
        names; if the second rename fails the first is undone, so a failure changes
        nothing. A reader sees the pair or nothing. The temp files are then unlinked (one
        that cannot be is a temp file of a dead writer, for :meth:`clean_temp`). Returns
        the paths removed (empty when the artifact was not there). A kind folder that is
        a symbolic link is refused (nothing outside the store is removed)."""
        r = self.ref(kind, key)
        d = r.path.parent
        if not _is_dir(d):
            if os.path.islink(d):
                raise WmbenchError(f"cannot remove artifact {kind}/{key} from {self.root}: "
                                   f"{_dir_error(d, OSError())}")
            return []
        suffix = _temp_suffix()
        moved: list[tuple[Path, Path]] = []
        with _dir_lock(d):
            try:
                for f in (r.manifest_path, r.path):
                    if os.path.lexists(f):
                        t = f.with_name(f.name + suffix)
                        os.replace(f, t)
                        moved.append((f, t))
            except OSError as e:
                for f, t in reversed(moved):
                    try:
                        os.replace(t, f)
                    except OSError:
                        pass
                raise WmbenchError(f"cannot remove artifact {kind}/{key} from {self.root}: "
                                   f"{_oserr(e)}") from None
        self._verified.pop((kind, key), None)
        removed = []
        for f, t in moved:
            try:
                t.unlink()
            except OSError:
                continue
            removed.append(f)
        return removed

    def remove_problem(self, problem: Problem) -> builtins.list[Path]:
        """Delete the files of a damaged artifact or an orphan (see :meth:`scan`): as
        :meth:`remove` for a valid key, else the odd file itself (under the lock)."""
        if not problem.key:
            return []  # the folder itself: left alone
        if KEY_RE.fullmatch(problem.key):
            return self.remove(problem.kind, problem.key)
        d = self.root / check_kind(problem.kind)
        out = []
        try:
            dfd = _kind_dir_fd(d)
        except OSError as e:
            raise WmbenchError(f"cannot remove from {d}: {_dir_error(d, e)}") from None
        try:
            with _flocked(dfd):
                for f in problem.files:
                    if f.parent != d:
                        continue
                    try:
                        os.unlink(f.name, dir_fd=dfd)
                        out.append(f)
                    except OSError as e:
                        raise WmbenchError(f"cannot remove {f}: {_oserr(e)}") from None
        finally:
            os.close(dfd)
        return out

    def quarantine(self, problem: Problem) -> builtins.list[Path]:
        """Move a problem's files to ``<root>/.quarantine/<kind>/`` (never deletes).

        Returns the new paths. A name already taken there gets ``.1``, ``.2``, ... .
        ``.quarantine`` and its kind folder must be real folders inside the root (a
        symbolic link is refused: nothing is moved out of the store).
        """
        if not problem.files:
            return []
        src = self.root / check_kind(problem.kind)
        dest_dir = self.root / QUARANTINE / problem.kind
        out = []
        sfd = qfd = None
        try:
            sfd = _kind_dir_fd(src)
            for d in (self.root / QUARANTINE, dest_dir):
                if os.path.islink(d):
                    raise WmbenchError(f"cannot quarantine {problem.name} in {self.root}: "
                                       f"{d} is a symbolic link (not followed out of the "
                                       "store)")
                try:
                    os.mkdir(d)
                except FileExistsError:
                    pass
            qfd = _kind_dir_fd(dest_dir)
            for f in problem.files:
                if f.parent != src or not _lexists(f.name, sfd):
                    continue
                name, n = f.name, 0
                while _lexists(name, qfd):
                    n += 1
                    name = f"{f.name}.{n}"
                os.rename(f.name, name, src_dir_fd=sfd, dst_dir_fd=qfd)
                out.append(dest_dir / name)
        except OSError as e:
            raise WmbenchError(f"cannot quarantine {problem.name} in {self.root}: "
                               f"{_oserr(e)}") from None
        finally:
            for fd in (sfd, qfd):
                if fd is not None:
                    os.close(fd)
        return out


@dataclass
class _Exam:
    """What :meth:`Store._examine` found."""

    man: dict[str, Any] | None = None
    data: bytes | None = None
    meta: pq.FileMetaData | None = None
    contracted: bool = False
    reason: str | None = None
    trusted: bool = False  # the contract was not checked again (an earlier pass, same files)
    sig: tuple | None = None  # the files' signatures, when unchanged while examined


# ---------------------------------------------------------------------------- helpers
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_DIRECTORY = getattr(os, "O_DIRECTORY", 0)
_READ = os.O_RDONLY | _NOFOLLOW | _NONBLOCK | _CLOEXEC


def parse_manifest(raw: bytes, kind: str, key: str) -> tuple[dict[str, Any] | None, str | None]:
    """(manifest, None) when ``raw`` is a well-formed manifest of kind/key, else (None, reason).

    At most MAX_MANIFEST_BYTES and MANIFEST_DEPTH levels of nesting: a hostile manifest is
    one damaged artifact, never a RecursionError in every command that lists the store."""
    if len(raw) > MAX_MANIFEST_BYTES:
        return None, f"manifest is {human(len(raw))}, over the limit of {human(MAX_MANIFEST_BYTES)}"
    try:
        man = loads_json(raw, "manifest", MANIFEST_DEPTH)
    except (ValueError, UnicodeDecodeError) as e:
        if "nested" in str(e):
            return None, f"manifest is corrupted: {e}"
        return None, "manifest is corrupted: not valid JSON"
    if not isinstance(man, dict):
        return None, f"manifest is not a JSON object (got {type(man).__name__})"
    if "kind" not in man:
        return None, "manifest has no kind"
    if man["kind"] != kind:
        return None, f"manifest kind {_quote(man['kind'])} does not match its folder {kind}"
    if "key" not in man:
        return None, "manifest has no key"
    if man["key"] != key:
        return None, f"manifest key {_quote(man['key'])} does not match its file name"
    sha = man.get("sha256")
    if sha is None:
        return None, "manifest has no sha256 (written by an older wmbench)"
    if not isinstance(sha, str) or not SHA_RE.fullmatch(sha):
        return None, "manifest sha256 is malformed"
    for field in ("bytes", "rows"):
        v = man.get(field)
        if not isinstance(v, int) or isinstance(v, bool) or v < 0:
            return None, f"manifest has no valid {field}"
    return man, None


def _shallow_one(r: ArtifactRef):
    try:
        raw = _read_manifest_file(r.manifest_path)
    except FileNotFoundError:
        return None, None, "not in the store", None
    except OSError as e:
        return None, None, f"manifest unreadable: {_oserr(e)}", None
    if raw is None:
        return None, None, "manifest is not a regular file", None
    man, reason = parse_manifest(raw, r.kind, r.key)
    return man, None, reason, None


def _pmap(fn, items: list) -> list:
    if len(items) < 8 or SCAN_THREADS <= 1:
        return [fn(x) for x in items]
    with ThreadPoolExecutor(max_workers=SCAN_THREADS) as ex:
        return list(ex.map(fn, items))


def _scandir(d: Path):  # a seam for the tests (an unreadable folder when run as root)
    return os.scandir(d)


def _entries(d: Path, files_only: bool = True, strict: bool = True) -> list[Path]:
    """The entries of a kind folder, sorted; ``files_only``: regular files only (a link
    is not one). An unreadable folder raises OSError (``strict``) or gives nothing."""
    try:
        with _scandir(d) as it:
            return sorted(Path(e.path) for e in it
                          if not files_only or e.is_file(follow_symlinks=False))
    except OSError:
        if strict:
            raise
        return []


def _listing(d: Path, files_only: bool = True) -> list[Path]:
    """:func:`_entries`, an unreadable folder one WmbenchError."""
    try:
        return _entries(d, files_only)
    except OSError as e:
        raise WmbenchError(f"cannot read {d}: {_oserr(e)}") from None


def _note(problems: list[Problem] | None, kind: str, reason: str) -> None:
    if problems is not None:
        problems.append(Problem(kind, "", reason, (), FOLDER_HINT))


def _is_regular(p: Path) -> bool:
    try:
        return stat.S_ISREG(os.lstat(p).st_mode)
    except (OSError, ValueError):
        return False


def _is_dir(p: Path) -> bool:
    try:
        return stat.S_ISDIR(os.lstat(p).st_mode)
    except (OSError, ValueError):
        return False


def _lexists(name: str, dfd: int) -> bool:
    try:
        os.stat(name, dir_fd=dfd, follow_symlinks=False)
        return True
    except FileNotFoundError:
        return False


def _mtime(p: Path) -> float:
    try:
        return os.lstat(p).st_mtime
    except OSError:
        return 0.0


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):
        return False
    except OSError:  # EPERM: it exists, owned by someone else
        return True
    return True


def _journal_line(kind: str, key: str, sig: tuple, contracted: bool) -> str:
    """``v2 kind key c|-`` and the 8 integers of both file signatures, space-separated."""
    return " ".join([JOURNAL_TAG, kind, key, "c" if contracted else "-",
                     *(str(v) for f in sig for v in f)])


def _signature(r: ArtifactRef) -> tuple | None:
    """(inode, size, mtime, ctime) of both files; None when one is missing (or a link)."""
    try:
        a, b = os.lstat(r.path), os.lstat(r.manifest_path)
    except OSError:
        return None
    if not (stat.S_ISREG(a.st_mode) and stat.S_ISREG(b.st_mode)):
        return None
    return tuple((x.st_ino, x.st_size, x.st_mtime_ns, x.st_ctime_ns) for x in (a, b))


def _read_regular(path: Path, limit: int) -> bytes | None:
    """The bytes of ``path`` if it is a regular file (not a link, FIFO, device), at most
    ``limit`` (None beyond, or when it is not regular). OSError when it cannot be opened."""
    fd = os.open(path, _READ)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode) or st.st_size > limit:
            return None
        data = _read_exact(fd, st.st_size)
        return data if len(data) <= limit else None
    finally:
        os.close(fd)


def _read_manifest_file(path: Path) -> bytes | None:
    """A manifest's bytes (None: not a regular file, or over MAX_MANIFEST_BYTES: the
    parser then reports it), never through a symbolic link."""
    try:
        return _read_regular(path, MAX_MANIFEST_BYTES)
    except OSError as e:
        if e.errno == getattr(__import__("errno"), "ELOOP", -1):
            return None
        raise


def _read_exact(fd: int, size: int) -> bytes:
    """Up to ``size`` bytes (fewer if the file is shorter now)."""
    parts, left = [], size
    while left > 0:
        b = os.read(fd, min(left, 16 << 20))
        if not b:
            break
        parts.append(b)
        left -= len(b)
    return b"".join(parts)


def _hash_fd(fd: int, size: int, keep: bool) -> tuple[str, bytes | None]:
    """(sha256 hex of the first ``size`` bytes, those bytes if ``keep``)."""
    if keep:
        data = _read_exact(fd, size)
        return hashlib.sha256(data).hexdigest(), data
    h = hashlib.sha256()
    left = size
    while left > 0:
        b = os.read(fd, min(left, 8 << 20))
        if not b:
            break
        h.update(b)
        left -= len(b)
    return h.hexdigest(), None


def _open_in(dfd: int, name: str) -> tuple[int | None, str | None]:
    """(fd, None) of a regular file in the folder ``dfd`` (never through a link, never
    blocking on a FIFO), else (None, why)."""
    import errno

    try:
        fd = os.open(name, _READ, dir_fd=dfd)
    except FileNotFoundError:
        return None, "missing"
    except OSError as e:
        if e.errno == errno.ELOOP:
            return None, "is a symbolic link (not followed)"
        return None, f"unreadable: {_oserr(e)}"
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        return None, "is not a regular file"
    return fd, None


def _read_pair(r: ArtifactRef) -> tuple[bytes | None, int | None, str | None]:
    """(manifest bytes, an open Parquet file descriptor, why one is None), opened as one
    consistent pair under the folder's shared lock. The caller closes the descriptor."""
    try:
        dfd = _kind_dir_fd(r.path.parent)
    except FileNotFoundError:
        return None, None, "not in the store"
    except OSError as e:
        return None, None, f"folder {_dir_error(r.path.parent, e)}"
    fm = fp = None
    try:
        with _flocked(dfd, shared=True):
            fm, why = _open_in(dfd, r.manifest_path.name)
            if fm is None:
                if why == "missing":
                    return None, None, ("not in the store" if not _lexists(r.path.name, dfd)
                                        else "manifest missing")
                return None, None, f"manifest {why}"
            fp, why = _open_in(dfd, r.path.name)
        # Renames after this point do not change what the open files hold.
        err = None if fp is not None else f"Parquet file {why}"
        try:
            raw = _read_exact(fm, MAX_MANIFEST_BYTES + 1)
        except OSError as e:
            if fp is not None:
                os.close(fp)
            return None, None, f"manifest unreadable: {_oserr(e)}"
        return raw, fp, err
    finally:
        if fm is not None:
            os.close(fm)
        os.close(dfd)


def _kind_dir_fd(d: Path, create: bool = False) -> int:
    """A descriptor of the real folder ``d`` (OSError for a symbolic link or a file);
    ``create``: make it first when missing (its parent: the store root)."""
    if create:
        try:
            os.mkdir(d)
        except FileExistsError:
            pass
        except FileNotFoundError:
            d.parent.mkdir(parents=True, exist_ok=True)
            os.mkdir(d)
    return os.open(d, os.O_RDONLY | _DIRECTORY | _NOFOLLOW | _CLOEXEC)


def _dir_error(d: Path, e: OSError) -> str:
    if os.path.islink(d):
        return f"{d} is a symbolic link (not followed out of the store)"
    return _oserr(e)


def _write_new(dfd: int, name: str, data: bytes) -> None:
    fd = os.open(name, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC, 0o644,
                 dir_fd=dfd)
    try:
        view = memoryview(data)
        while view:
            n = os.write(fd, view)
            view = view[n:]
    finally:
        os.close(fd)


@contextmanager
def _flocked(fd: int, shared: bool = False) -> Iterator[None]:
    """A flock on an open folder: exclusive while a writer renames its pair of files,
    shared while a reader opens a pair. Best effort: without flock, readers retry instead.
    The lock goes with the descriptor."""
    locked = False
    if fcntl is not None:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH if shared else fcntl.LOCK_EX)
            locked = True
        except OSError:
            pass
    try:
        yield
    finally:
        if locked:
            try:
                fcntl.flock(fd, fcntl.LOCK_UN)
            except OSError:
                pass


@contextmanager
def _dir_lock(d: Path, shared: bool = False) -> Iterator[None]:
    """The folder lock by path (kept for callers outside this module)."""
    try:
        fd = _kind_dir_fd(d)
    except OSError:
        yield
        return
    try:
        with _flocked(fd, shared):
            yield
    finally:
        os.close(fd)


_TEMP_SEQ = itertools.count()


def _temp_suffix() -> str:
    """``.tmp-<pid>-<n>`` (TEMP_RE): unique across processes (pid) and across the threads of
    one (a nanosecond clock and a counter: two threads writing at once, as a study's rank
    tables do, never share a temporary name)."""
    return f".tmp-{os.getpid()}-{time.time_ns()}{next(_TEMP_SEQ) % 1000:03d}"


def _quote(v: Any) -> str:
    """repr of a (possibly hostile) name, short and without rich markup brackets."""
    s = repr(v)
    s = s if len(s) <= 60 else s[:57] + "..."
    return s.replace("[", "(").replace("]", ")")


def _oserr(e: OSError) -> str:
    return e.strerror or str(e) or type(e).__name__


def _short(e: Exception) -> str:
    s = str(e).splitlines()[0][:160] if str(e) else type(e).__name__
    return s.replace("[", "(").replace("]", ")")

"""The artifact store: ``<root>/<kind>/<key>.parquet`` plus ``<key>.json`` manifest.

key = sha256 of the canonical JSON of (kind, resolved config, upstream artifact
keys, schema version), first 20 hex digits. Both files are written to a
temporary name and renamed, Parquet first and manifest last: an artifact
exists only once its manifest does, so a killed run leaves nothing that reads
as complete.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import time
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

SCHEMA_VERSION = 1
KEY_LEN = 20


def default_root() -> Path:
    """$WMBENCH_STORE if set, else ./artifacts."""
    return Path(os.environ.get("WMBENCH_STORE") or "artifacts")


def artifact_key(kind: str, config: Any, inputs: dict[str, str] | None = None) -> str:
    payload = {"kind": kind, "config": config, "inputs": inputs or {}, "schema": SCHEMA_VERSION}
    return hashlib.sha256(canonical_json(payload).encode()).hexdigest()[:KEY_LEN]


@lru_cache(maxsize=1)
def _git_commit() -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "HEAD"],
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def _library_versions() -> dict[str, str]:
    import duckdb
    import numpy

    versions = {"numpy": numpy.__version__, "pyarrow": pa.__version__,
                "duckdb": duckdb.__version__}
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


class Store:
    """A directory of artifacts. Cheap to construct; nothing is created until written."""

    def __init__(self, root: str | Path | None = None):
        self.root = Path(root) if root is not None else default_root()

    # -- addressing -------------------------------------------------------------
    def ref(self, kind: str, key: str) -> ArtifactRef:
        d = self.root / kind
        return ArtifactRef(kind, key, d / f"{key}.parquet", d / f"{key}.json")

    def exists(self, kind: str, key: str) -> bool:
        r = self.ref(kind, key)
        return r.path.is_file() and r.manifest_path.is_file()

    # -- reading ----------------------------------------------------------------
    def manifest(self, kind: str, key: str) -> dict[str, Any]:
        r = self.ref(kind, key)
        try:
            return json.loads(r.manifest_path.read_text())
        except FileNotFoundError:
            raise WmbenchError(f"artifact {kind}/{key} not found in {self.root}") from None
        except (json.JSONDecodeError, OSError) as e:
            raise WmbenchError(f"artifact {kind}/{key}: manifest is corrupted ({e}); "
                               "rerun the command with --force to rebuild it") from None

    def read(self, kind: str, key: str, columns: list[str] | None = None) -> pa.Table:
        r = self.ref(kind, key)
        if not self.exists(kind, key):
            raise WmbenchError(f"artifact {kind}/{key} not found in {self.root}")
        try:
            return pq.read_table(r.path, columns=columns)
        except (pa.ArrowException, OSError) as e:
            raise WmbenchError(f"artifact {kind}/{key} is corrupted ({_short(e)}); "
                               "rerun the command with --force to rebuild it") from None

    def check(self, kind: str, key: str) -> None:
        """Cheap integrity check (manifest parses, Parquet footer readable, row count)."""
        man = self.manifest(kind, key)
        try:
            meta = pq.read_metadata(self.ref(kind, key).path)
        except (pa.ArrowException, OSError) as e:
            raise WmbenchError(f"artifact {kind}/{key} is corrupted ({_short(e)}); "
                               "rerun the command with --force to rebuild it") from None
        if meta.num_rows != man.get("rows"):
            raise WmbenchError(f"artifact {kind}/{key} is corrupted (rows {meta.num_rows} != "
                               f"manifest {man.get('rows')}); rerun with --force to rebuild it")

    # -- writing ----------------------------------------------------------------
    def write(self, kind: str, key: str, table: pa.Table, config: Any,
              inputs: dict[str, str] | None = None, wall_s: float | None = None,
              extra: dict[str, Any] | None = None) -> ArtifactRef:
        """Atomically write (or replace) an artifact. Adds an ``artifact`` key column."""
        r = self.ref(kind, key)
        r.path.parent.mkdir(parents=True, exist_ok=True)
        if "artifact" not in table.column_names:
            table = table.append_column("artifact", pa.array([key] * table.num_rows, pa.string()))
        manifest = {
            "kind": kind, "key": key, "schema": SCHEMA_VERSION, "config": config,
            "inputs": inputs or {}, "wmbench_version": wmbench.__version__,
            "libraries": _library_versions(), "git_commit": _git_commit(),
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
            "wall_s": None if wall_s is None else round(float(wall_s), 4),
            "rows": table.num_rows, "columns": table.column_names, **(extra or {}),
        }
        suffix = f".tmp-{os.getpid()}-{time.monotonic_ns()}"
        tmp_pq = r.path.with_name(r.path.name + suffix)
        tmp_js = r.manifest_path.with_name(r.manifest_path.name + suffix)
        try:
            # A replaced artifact is invalid from the moment its data changes until its
            # new manifest lands; drop the old manifest first so it never pairs with new data.
            pq.write_table(table, tmp_pq)
            tmp_js.write_text(json.dumps(manifest, indent=1, sort_keys=True, default=str))
            if r.manifest_path.exists():
                r.manifest_path.unlink()
            os.replace(tmp_pq, r.path)
            os.replace(tmp_js, r.manifest_path)
        finally:
            for t in (tmp_pq, tmp_js):
                if t.exists():
                    t.unlink()
        return r

    # -- listing ----------------------------------------------------------------
    def kinds(self) -> list[str]:
        if not self.root.is_dir():
            return []
        return sorted(d.name for d in self.root.iterdir()
                      if d.is_dir() and any(d.glob("*.parquet")))

    def list(self, kind: str | None = None) -> list[dict[str, Any]]:
        """Manifests of complete artifacts, oldest first."""
        out = []
        for k in [kind] if kind else self.kinds():
            for m in sorted((self.root / k).glob("*.json")):
                if (self.root / k / f"{m.stem}.parquet").is_file():
                    try:
                        out.append(json.loads(m.read_text()))
                    except (json.JSONDecodeError, OSError):
                        out.append({"kind": k, "key": m.stem, "created": "?", "corrupted": True})
        return sorted(out, key=lambda m: str(m.get("created")))

    def find(self, key_prefix: str) -> tuple[str, str]:
        """Resolve a (possibly shortened) key to (kind, key), across all kinds."""
        hits = [(m["kind"], m["key"]) for m in self.list()
                if str(m.get("key", "")).startswith(key_prefix)]
        if len(hits) == 0:
            raise WmbenchError(f"no artifact with key {key_prefix!r} in {self.root}")
        kinds = {k for k, _ in hits}
        keys = {key for _, key in hits}
        if len(keys) > 1:
            raise WmbenchError(f"key prefix {key_prefix!r} is ambiguous ({len(keys)} matches)")
        # Companion tables share a key (e.g. replay + replay_steps); prefer the main one.
        kind = sorted(kinds, key=lambda k: (k.endswith("_steps"), k))[0]
        return kind, hits[0][1]


def _short(e: Exception) -> str:
    return str(e).splitlines()[0][:160] if str(e) else type(e).__name__

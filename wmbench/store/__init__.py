"""Content-addressed Parquet artifacts with manifests, and DuckDB views over them."""

from wmbench.store.store import SCHEMA_VERSION, Store, default_root

__all__ = ["SCHEMA_VERSION", "Store", "default_root"]

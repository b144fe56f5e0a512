"""Statistics over artifacts, as SQL files that DuckDB runs (``wmbench/stats/sql``)."""

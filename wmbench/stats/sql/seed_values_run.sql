-- seed_values_run.sql (v1): per-seed values of one column of per-run artifacts
-- (replay, closedloop: one row per observer, condition and seed), in the long
-- shape every score shares (metric, observer, obs_idx, condition, cond_idx, seed,
-- h, value, weight, agg). NULL, NaN and infinite values are dropped (recovery_s
-- of a run without an outage); h is 0 and weight 1, so scores.sql takes a plain
-- mean over seeds. The filter is isfinite(), not NOT isnan(): DuckDB 2.0.1 folds
-- isnan() to false on a Parquet column whose min/max statistics are finite, which
-- lets NaN through.
-- Parameters: $metric (name given to these rows), $files (list of Parquet paths),
--   $column (the column read), $agg ('mean'), $observers and $conditions (lists;
--   obs_idx / cond_idx are 0-based positions in them, rows outside are dropped).
-- Used by: wmbench.stats.rank (creates table seed_values).
WITH runs AS (
    SELECT observer, condition, seed, COLUMNS(lambda c: c = $column) AS value
    FROM read_parquet($files, union_by_name = true)
)
SELECT $metric::VARCHAR AS metric,
       observer::VARCHAR AS observer,
       (list_position($observers, observer) - 1)::INTEGER AS obs_idx,
       condition::VARCHAR AS condition,
       (list_position($conditions, condition) - 1)::INTEGER AS cond_idx,
       seed::INTEGER AS seed,
       0::INTEGER AS h,
       value::DOUBLE AS value,
       1.0::DOUBLE AS weight,
       $agg::VARCHAR AS agg
FROM runs
WHERE value IS NOT NULL AND isfinite(value)
  AND list_position($observers, observer) IS NOT NULL
  AND list_position($conditions, condition) IS NOT NULL

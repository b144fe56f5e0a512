-- spearman.sql (v1): Spearman rho = Pearson correlation of average ranks (tied
-- values share the mean of the ranks they span, as scipy.stats.spearmanr), per
-- (metric, rep): pooled over all observer-condition pairs (condition NULL) and
-- per condition (over observers). rho is NULL where it is undefined (fewer than
-- two pairs, or one of the scores constant), and clamped to [-1, 1] against
-- rounding. Rows with x or y missing are left out.
-- Parameters: none. Reads: pairs.
WITH p AS (
    SELECT metric, rep, condition, cond_idx, x, y FROM pairs
    WHERE x IS NOT NULL AND y IS NOT NULL
),
-- average rank = (rank() + count of values <= x) / 2: the lowest and highest rank a
-- group of tied values spans, both from one sort per window.
pooled AS (
    SELECT metric, rep,
           (rank() OVER wx + count(*) OVER (wx RANGE BETWEEN UNBOUNDED PRECEDING AND CURRENT ROW))
             / 2.0 AS rx,
           (rank() OVER wy + count(*) OVER (wy RANGE BETWEEN UNBOUNDED PRECEDING AND CURRENT ROW))
             / 2.0 AS ry
    FROM p
    WINDOW wx AS (PARTITION BY metric, rep ORDER BY x),
           wy AS (PARTITION BY metric, rep ORDER BY y)
),
per_cond AS (
    SELECT metric, rep, condition, cond_idx,
           (rank() OVER wx + count(*) OVER (wx RANGE BETWEEN UNBOUNDED PRECEDING AND CURRENT ROW))
             / 2.0 AS rx,
           (rank() OVER wy + count(*) OVER (wy RANGE BETWEEN UNBOUNDED PRECEDING AND CURRENT ROW))
             / 2.0 AS ry
    FROM p
    WINDOW wx AS (PARTITION BY metric, rep, condition ORDER BY x),
           wy AS (PARTITION BY metric, rep, condition ORDER BY y)
),
raw AS (
    SELECT metric, rep, NULL::VARCHAR AS condition, NULL::INTEGER AS cond_idx,
           count(*) AS n, corr(rx, ry) AS r
    FROM pooled GROUP BY metric, rep
    UNION ALL
    SELECT metric, rep, condition, cond_idx, count(*) AS n, corr(rx, ry) AS r
    FROM per_cond GROUP BY metric, rep, condition, cond_idx
)
SELECT metric, rep, condition, cond_idx, n,
       CASE WHEN r IS NULL OR isnan(r) THEN NULL ELSE greatest(-1.0, least(1.0, r)) END AS rho
FROM raw

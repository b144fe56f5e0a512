-- scores.sql (v1): one score per (metric, rep, observer, condition) from the
-- per-seed rows of seed_values, each seed weighted by its count in seed_weights:
--   per step h:  m_h = sum(weight * cnt * value) / sum(weight * cnt)
--   score = mean over h of m_h (agg 'mean': mean over seeds of a per-run value)
--        or mean over h of sqrt(m_h) (agg 'rms': RMSE over all forks and seeds).
-- n_seeds: distinct seeds that entered the score (seed_weights has one row per
-- (rep, condition, seed), so count(*) per step counts distinct seeds).
-- Parameters: none. Reads: seed_values, seed_weights.
WITH per_h AS (
    SELECT v.metric, w.rep, v.obs_idx, v.cond_idx, v.h,
           any_value(v.observer) AS observer, any_value(v.condition) AS condition,
           any_value(v.agg) AS agg,
           sum(v.weight * w.cnt * v.value) / sum(v.weight * w.cnt) AS m,
           count(*) AS n_seeds
    FROM seed_values v
    JOIN seed_weights w ON v.cond_idx = w.cond_idx AND v.seed = w.seed
    GROUP BY v.metric, w.rep, v.obs_idx, v.cond_idx, v.h
)
SELECT metric, rep, any_value(observer) AS observer, obs_idx,
       any_value(condition) AS condition, cond_idx,
       avg(CASE WHEN agg = 'rms' THEN sqrt(m) ELSE m END) AS score,
       max(n_seeds) AS n_seeds
FROM per_h
GROUP BY metric, rep, obs_idx, cond_idx

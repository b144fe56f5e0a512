-- pairs.sql (v1): each offline score x (every metric of $metrics) beside the
-- target score y ($target) per (rep, observer, condition). A full outer join, so
-- an observer-condition pair that only one side has shows up with x or y NULL:
-- wmbench.stats.rank reports those (mismatch) instead of dropping them.
-- Parameters: $metrics (list of offline score names), $target.
-- Reads: scores.
WITH names AS (SELECT unnest($metrics) AS metric),
m AS (
    SELECT s.* FROM scores s WHERE list_contains($metrics, s.metric)
),
t AS (
    SELECT n.metric, s.rep, s.observer, s.obs_idx, s.condition, s.cond_idx,
           s.score AS y, s.n_seeds AS n_seeds_y
    FROM scores s CROSS JOIN names n
    WHERE s.metric = $target
)
SELECT coalesce(m.metric, t.metric) AS metric,
       coalesce(m.rep, t.rep) AS rep,
       coalesce(m.observer, t.observer) AS observer,
       coalesce(m.obs_idx, t.obs_idx) AS obs_idx,
       coalesce(m.condition, t.condition) AS condition,
       coalesce(m.cond_idx, t.cond_idx) AS cond_idx,
       m.score AS x, t.y,
       m.n_seeds AS n_seeds_x, t.n_seeds_y
FROM m FULL OUTER JOIN t
  ON m.metric = t.metric AND m.rep = t.rep
 AND m.observer = t.observer AND m.condition = t.condition

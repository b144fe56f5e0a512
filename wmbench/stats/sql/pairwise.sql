-- pairwise.sql (v1): pairwise ordering agreement per (metric, rep, condition).
-- Over the observer pairs whose target values differ (n_pairs), n_agree counts
-- those the offline score orders the same way: sign(x_a - x_b) = sign(y_a - y_b).
-- A tie in the offline score on such a pair counts as disagreement (it does not
-- order them); pairs tied in the target are left out (there is no order to
-- reproduce) and counted in n_target_ties.
-- Parameters: none. Reads: pairs.
WITH p AS (
    SELECT metric, rep, condition, cond_idx, obs_idx, x, y FROM pairs
    WHERE x IS NOT NULL AND y IS NOT NULL
)
SELECT a.metric, a.rep, a.condition, a.cond_idx,
       count(*) FILTER (WHERE a.y <> b.y) AS n_pairs,
       count(*) FILTER (WHERE a.y <> b.y AND sign(a.x - b.x) = sign(a.y - b.y)) AS n_agree,
       count(*) FILTER (WHERE a.y = b.y) AS n_target_ties
FROM p a
JOIN p b ON a.metric = b.metric AND a.rep = b.rep AND a.condition = b.condition
        AND a.obs_idx < b.obs_idx
GROUP BY a.metric, a.rep, a.condition, a.cond_idx

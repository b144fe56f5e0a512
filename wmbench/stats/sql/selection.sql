-- selection.sql (v1): selection by the offline score, per (metric, rep, condition).
--   chosen   = argmin x; ties go to the earliest observer in the --observers order
--   oracle   = argmin y (the closed-loop best), same tie rule
--   regret   = y(chosen) - min y  (>= 0, in the target's unit)
--   top1_ok  = y(chosen) = min y: the chosen observer is a closed-loop best (so a
--              tie for the closed-loop best is not a failure)
--   choice_tied = more than one observer shares the best offline score
-- Parameters: none. Reads: pairs (rows with x and y both present).
WITH p AS (
    SELECT metric, rep, condition, cond_idx, observer, obs_idx, x, y,
           min(x) OVER (PARTITION BY metric, rep, condition) AS x_min
    FROM pairs
    WHERE x IS NOT NULL AND y IS NOT NULL
),
g AS (
    SELECT metric, rep, condition, cond_idx,
           count(*) AS n_observers,
           arg_min(observer, (x, obs_idx)) AS chosen,
           arg_min(x, (x, obs_idx)) AS x_chosen,
           arg_min(y, (x, obs_idx)) AS y_chosen,
           arg_min(observer, (y, obs_idx)) AS oracle,
           min(y) AS y_best,
           count(*) FILTER (WHERE x = x_min) > 1 AS choice_tied
    FROM p
    GROUP BY metric, rep, condition, cond_idx
)
SELECT metric, rep, condition, cond_idx, n_observers, chosen, oracle,
       x_chosen, y_chosen, y_best,
       y_chosen - y_best AS regret,
       y_chosen = y_best AS top1_ok,
       choice_tied
FROM g

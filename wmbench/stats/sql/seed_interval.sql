-- seed_interval.sql (v2): the 95% basic bootstrap interval over evaluation seeds of
-- every statistic of rank_stats: with t the statistic on the data (rep 0) and q(p)
-- the p-quantile over the seed-bootstrap replicates rep >= 1 (quantile_cont, the same
-- linear interpolation as numpy.percentile), [2 t - q(0.975), 2 t - q(0.025)], clipped
-- to the statistic's range (rho in [-1, 1], counts in [0, n_conditions], ...); the same,
-- unclipped, for the mean-regret difference against $compare when one is given. A
-- resampled mean is noisier than the data's, so a rank statistic of resampled means is
-- biased; reflecting the replicates about t removes that bias to first order
-- (docs/statistics.md, "Intervals"). A statistic undefined in a replicate (NULL) is
-- left out of it; n says how many count; lo/hi are NULL when t is undefined.
-- Parameters: $compare (metric name or NULL). Reads: rank_stats.
WITH stats AS (
    SELECT metric, rep, {{statistics}}
    FROM rank_stats
),
long AS (
    UNPIVOT stats ON COLUMNS(* EXCLUDE (metric, rep)) INTO NAME statistic VALUE value
),
diff AS (
    SELECT a.metric, a.rep, 'diff_regret_mean' AS statistic,
           a.regret_mean - b.regret_mean AS value
    FROM rank_stats a JOIN rank_stats b ON a.rep = b.rep AND b.metric = $compare
    WHERE a.metric <> $compare
),
allv AS (
    SELECT metric, rep, statistic, value FROM long
    UNION ALL
    SELECT metric, rep, statistic, value FROM diff
),
est AS (
    SELECT metric, statistic, value AS t FROM allv WHERE rep = 0
),
q AS (
    SELECT metric, statistic,
           quantile_cont(value, 0.025) AS q_lo,
           quantile_cont(value, 0.975) AS q_hi,
           count(value) AS n
    FROM allv WHERE rep >= 1
    GROUP BY metric, statistic
),
bounds AS (
    {{bounds}}
)
SELECT q.metric, q.statistic,
       CASE WHEN e.t IS NOT NULL AND q.n > 0 THEN
           least(greatest(2 * e.t - q.q_hi, coalesce(b.lower, '-inf'::DOUBLE)),
                 coalesce(b.upper, 'inf'::DOUBLE)) END AS lo,
       CASE WHEN e.t IS NOT NULL AND q.n > 0 THEN
           least(greatest(2 * e.t - q.q_lo, coalesce(b.lower, '-inf'::DOUBLE)),
                 coalesce(b.upper, 'inf'::DOUBLE)) END AS hi,
       q.n
FROM q
LEFT JOIN est e USING (metric, statistic)
LEFT JOIN bounds b USING (metric, statistic)

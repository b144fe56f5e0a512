-- bootstrap.sql (v1): paired bootstrap over conditions of the difference in mean
-- regret between each metric A and $compare (B). With d_c = regret_A(c) -
-- regret_B(c) at rep 0, replicate b is the mean of d over the conditions that
-- boot_idx lists for it (C draws with replacement, made in Python with
-- numpy.random.default_rng(boot_seed).integers(0, C, (n_boot, C))); A and B use the
-- same draws, which keeps the pairing. Interval: the 2.5% and 97.5% quantiles of
-- the replicate means (quantile_cont = numpy.percentile's linear method).
-- Parameters: $compare. Reads: selection (rep 0), boot_idx (rep, pos, cond_idx).
WITH d AS (
    SELECT a.metric, a.cond_idx, a.regret - b.regret AS diff
    FROM selection a
    JOIN selection b ON b.metric = $compare AND b.rep = 0 AND a.cond_idx = b.cond_idx
    WHERE a.rep = 0 AND a.metric <> $compare
),
observed AS (
    SELECT metric, avg(diff) AS diff_regret_mean, count(*) AS n_conditions
    FROM d GROUP BY metric
),
reps AS (
    SELECT d.metric, i.rep, avg(d.diff) AS m
    FROM boot_idx i JOIN d ON d.cond_idx = i.cond_idx
    GROUP BY d.metric, i.rep
)
SELECT o.metric, $compare::VARCHAR AS compare, o.diff_regret_mean, o.n_conditions,
       quantile_cont(r.m, 0.025) AS diff_lo,
       quantile_cont(r.m, 0.975) AS diff_hi,
       count(r.m) AS n_boot
FROM observed o JOIN reps r USING (metric)
GROUP BY o.metric, o.diff_regret_mean, o.n_conditions

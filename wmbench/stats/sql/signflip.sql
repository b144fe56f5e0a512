-- signflip.sql (v1): paired sign-flip permutation test of the per-condition
-- regret differences d_c = regret_A(c) - regret_B(c) (B = $compare), two-sided:
--   p = (1 + #{b : |mean_c(s_bc * d_c)| >= |mean_c(d_c)|}) / (n_perm + 1)
-- with signs s_bc = +-1 drawn in Python (numpy.random.default_rng([boot_seed, 1])
-- .integers(0, 2, (n_perm, C)) * 2 - 1). The +1 counts the observed assignment, so
-- p >= 1/(n_perm + 1). ">=" allows a relative 1e-9 so that a replicate equal to the
-- observed mean up to summation-order rounding counts; all d_c = 0 gives p = 1.
-- Parameters: $compare. Reads: selection (rep 0), signs (rep, cond_idx, sign).
WITH d AS (
    SELECT a.metric, a.cond_idx, a.regret - b.regret AS diff
    FROM selection a
    JOIN selection b ON b.metric = $compare AND b.rep = 0 AND a.cond_idx = b.cond_idx
    WHERE a.rep = 0 AND a.metric <> $compare
),
observed AS (
    SELECT metric, avg(diff) AS m_obs FROM d GROUP BY metric
),
flips AS (
    SELECT d.metric, s.rep, avg(s.sign * d.diff) AS m
    FROM signs s JOIN d ON d.cond_idx = s.cond_idx
    GROUP BY d.metric, s.rep
)
SELECT o.metric, $compare::VARCHAR AS compare, o.m_obs AS diff_regret_mean,
       count(*) AS n_perm,
       count(*) FILTER (WHERE abs(f.m) >= abs(o.m_obs) * (1 - 1e-9)) AS n_extreme,
       (1 + count(*) FILTER (WHERE abs(f.m) >= abs(o.m_obs) * (1 - 1e-9)))
         / (count(*) + 1) AS p_signflip
FROM observed o JOIN flips f USING (metric)
GROUP BY o.metric, o.m_obs

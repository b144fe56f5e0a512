-- rank_stats.sql (v1): the ranking statistics per (metric, rep):
--   rho              pooled Spearman rho (spearman.sql, condition NULL)
--   rho_cond_median, rho_cond_min
--                    median (interpolated, as numpy.median) and minimum of the
--                    per-condition rho; conditions where rho is undefined are
--                    left out, n_rho_cond says how many count
--   pairwise_acc     sum(n_agree) / sum(n_pairs) over conditions (pairwise.sql)
--   top1_failures    conditions where the chosen observer is not a closed-loop
--                    best; top1_acc = 1 - failures / n_conditions
--   regret_mean, regret_median, regret_max   over conditions (selection.sql)
--   regret_cvar      CVaR: mean regret over the cvar_k worst conditions,
--                    cvar_k = ceil($cvar_pct * C / 100) (5 of 24 at 20%)
-- Parameters: $cvar_pct (integer percent, 1..100), $metrics (output order).
-- Reads: rho, pairwise, selection.
WITH sel AS (
    SELECT metric, rep, count(*) AS n_conditions, max(n_observers) AS n_observers,
           count(*) FILTER (WHERE NOT top1_ok) AS top1_failures,
           avg(CASE WHEN top1_ok THEN 1.0 ELSE 0.0 END) AS top1_acc,
           avg(regret) AS regret_mean,
           quantile_cont(regret, 0.5) AS regret_median,
           max(regret) AS regret_max,
           count(*) FILTER (WHERE choice_tied) AS n_choice_tied
    FROM selection GROUP BY metric, rep
),
worst AS (
    SELECT metric, rep, regret,
           row_number() OVER (PARTITION BY metric, rep ORDER BY regret DESC) AS r,
           count(*) OVER (PARTITION BY metric, rep) AS c
    FROM selection
),
cvar AS (
    SELECT metric, rep, (max(c) * $cvar_pct + 99) // 100 AS cvar_k,
           avg(regret) AS regret_cvar
    FROM worst
    WHERE r <= (c * $cvar_pct + 99) // 100
    GROUP BY metric, rep
),
pooled AS (
    SELECT metric, rep, rho FROM rho WHERE condition IS NULL
),
cond AS (
    SELECT metric, rep, quantile_cont(rho, 0.5) AS rho_cond_median,
           min(rho) AS rho_cond_min, count(rho) AS n_rho_cond
    FROM rho WHERE condition IS NOT NULL GROUP BY metric, rep
),
pw AS (
    SELECT metric, rep, sum(n_agree) / nullif(sum(n_pairs), 0) AS pairwise_acc,
           sum(n_pairs) AS n_pairs
    FROM pairwise GROUP BY metric, rep
)
SELECT sel.metric, sel.rep, sel.n_observers, sel.n_conditions,
       pooled.rho, cond.rho_cond_median, cond.rho_cond_min, cond.n_rho_cond,
       pw.pairwise_acc, pw.n_pairs,
       sel.top1_failures, sel.top1_acc,
       sel.regret_mean, sel.regret_median, sel.regret_max,
       cvar.cvar_k, cvar.regret_cvar, sel.n_choice_tied
FROM sel
LEFT JOIN pooled USING (metric, rep)
LEFT JOIN cond USING (metric, rep)
LEFT JOIN pw USING (metric, rep)
LEFT JOIN cvar USING (metric, rep)
ORDER BY list_position($metrics, sel.metric), sel.rep

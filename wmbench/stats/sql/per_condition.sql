-- per_condition.sql (v1): the per-condition detail at rep 0 (the data itself):
-- chosen observer, closed-loop oracle, their target values, regret, top-1 hit,
-- offline tie flag, the condition's Spearman rho and pairwise agreement.
-- Parameters: $metrics (output order). Reads: selection, rho, pairwise.
SELECT s.metric, s.condition, s.cond_idx, s.n_observers, s.chosen, s.oracle,
       s.x_chosen, s.y_chosen, s.y_best, s.regret, s.top1_ok, s.choice_tied,
       r.rho, pw.n_agree, pw.n_pairs,
       pw.n_agree / nullif(pw.n_pairs, 0) AS pairwise_acc
FROM selection s
LEFT JOIN rho r
  ON r.metric = s.metric AND r.rep = s.rep AND r.condition = s.condition
LEFT JOIN pairwise pw
  ON pw.metric = s.metric AND pw.rep = s.rep AND pw.condition = s.condition
WHERE s.rep = 0
ORDER BY list_position($metrics, s.metric), s.cond_idx

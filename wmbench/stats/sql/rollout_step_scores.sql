-- rollout_step_scores.sql (v3): the step-H scores of rollout units per
-- (observer, condition): pos_m / head_rad, each seed's RMSE over its forks at
-- h = horizon averaged over seeds (the paper's score), and pospool_m / headpool_rad,
-- the RMSE over all forks of all seeds at h = horizon.
-- Parameters: $files (rollout unit Parquet files). Rows in (observer, condition) order:
-- a figure draws its points in row order, so the order is part of its bytes.
SELECT observer, condition, any_value(horizon) AS horizon, any_value(k_label) AS k_label,
       avg(pos_rmse_m) AS pos_m, avg(head_rmse_rad) AS head_rad,
       sqrt(sum(n_forks * pos_mse_m2) / sum(n_forks)) AS pospool_m,
       sqrt(sum(n_forks * head_mse_rad2) / sum(n_forks)) AS headpool_rad
FROM read_parquet($files, union_by_name = true)
WHERE h = horizon AND n_forks > 0
GROUP BY observer, condition
ORDER BY observer, condition

-- rollout_step_scores.sql (v1): the step-H score of rollout units per
-- (observer, condition): RMSE over all forks of all seeds at h = horizon.
-- Parameters: $files (rollout unit Parquet files).
SELECT observer, condition, any_value(horizon) AS horizon, any_value(k_label) AS k_label,
       sqrt(sum(n_forks * pos_mse_m2) / sum(n_forks)) AS pos_m,
       sqrt(sum(n_forks * head_mse_rad2) / sum(n_forks)) AS head_rad
FROM read_parquet($files, union_by_name = true)
WHERE h = horizon AND n_forks > 0
GROUP BY observer, condition

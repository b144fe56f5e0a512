-- growth.sql (v1): error-growth curve of measurement-free / k-updated rollouts.
-- Per observer and rollout step h: RMSE over all forks of all seeds,
-- sqrt(sum(n_forks * mse) / sum(n_forks)), for position and heading.
-- Parameters: $files (rollout unit Parquet files, one horizon each), $observers
-- (list, for row order).
SELECT observer, h,
       sqrt(sum(n_forks * pos_mse_m2) / sum(n_forks)) AS pos_rmse_m,
       sqrt(sum(n_forks * head_mse_rad2) / sum(n_forks)) AS head_rmse_rad,
       sum(n_forks) AS n_forks
FROM read_parquet($files, union_by_name = true)
WHERE n_forks > 0
GROUP BY observer, h
ORDER BY list_position($observers, observer), h

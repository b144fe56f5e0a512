-- Replay error of the EKF at nominal, scored against s_k (what paper timing scores)
-- and against s_{k+1}. Needs: wmbench replay -o ekf -c nominal --seeds 100
-- Run:   wmbench sql --file docs/queries/replay_vs_next_state.sql
WITH tk AS (
    SELECT key FROM artifacts
    WHERE kind = 'trajectories'
      AND json_extract_string(config, '$.episode.timing') = 'paper'
      AND json_extract(config, '$.seeds')::INT = 100
      AND json_extract_string(config, '$.condition.name') = 'nominal'),
t AS (SELECT seed, step, x_m, y_m, x_true_m, y_true_m
      FROM trajectories WHERE artifact IN (SELECT key FROM tk)),
rk AS (SELECT key FROM artifacts
       WHERE kind = 'replay_steps'
         AND json_extract_string(inputs, '$.trajectories') IN (SELECT key FROM tk)),
r AS (SELECT * FROM replay_steps WHERE artifact IN (SELECT key FROM rk) AND observer = 'ekf')
SELECT sqrt(avg((r.x_est_m - t.x_true_m) ^ 2 + (r.y_est_m - t.y_true_m) ^ 2)) AS rmse_vs_s_k,
       sqrt(avg((r.x_est_m - t2.x_m) ^ 2 + (r.y_est_m - t2.y_m) ^ 2)) AS rmse_vs_s_k_plus_1
FROM r
JOIN t ON t.seed = r.seed AND t.step = r.step
JOIN t AS t2 ON t2.seed = r.seed AND t2.step = r.step + 1

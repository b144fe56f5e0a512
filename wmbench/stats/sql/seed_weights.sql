-- seed_weights.sql (v1): how many times each (condition, seed) counts in each
-- resample rep. rep 0 is the data itself (every seed once); reps 1..N are the
-- seed bootstrap: per condition, the evaluation seeds drawn with replacement in
-- Python (wmbench.stats.rank.seed_resample_counts), cnt = times drawn. The same
-- weights apply to every score, so metric and target share each resample.
-- Parameters: none. Reads: seed_values, seed_resamples (rep, cond_idx, seed, cnt;
--   empty without --seed-bootstrap).
SELECT DISTINCT 0::INTEGER AS rep, cond_idx, seed, 1::INTEGER AS cnt
FROM seed_values
UNION ALL
SELECT rep::INTEGER, cond_idx::INTEGER, seed::INTEGER, cnt::INTEGER
FROM seed_resamples
WHERE cnt > 0

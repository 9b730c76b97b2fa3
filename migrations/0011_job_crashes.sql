-- Poison jobs (issue 19, item 3): how many server processes died while running a job.
--
-- `attempts` counts claims, and a claim also ends in a transient error or a shutdown, so it
-- cannot tell a job that kills the process (an abort on allocation failure, a stack overflow)
-- from one that was merely unlucky. `crashes` counts only the starts that found the job still
-- `running` under a dead process of this data directory; the start that finds the second crash
-- quarantines the job (fails it with the reason) instead of running it a third time, so a job
-- that takes the server down cannot take it down forever.
ALTER TABLE job ADD COLUMN crashes INTEGER NOT NULL DEFAULT 0 CHECK (crashes >= 0);

-- geolift schema, version 16: an attempt a worker handed back when asked to stop (SIGTERM at a
-- Slurm time limit or scancel, SIGINT) ends as 'released', with the reason in `error`: the unit
-- was queued again at once, and unlike a lost lease it does not count towards max_lost_leases.
-- (Version 15 wrote these as 'lost' with an error starting "released: "; they are renamed here.)
ALTER TABLE job_unit_attempts DROP CONSTRAINT job_unit_attempts_outcome_check;
ALTER TABLE job_unit_attempts
  ADD CONSTRAINT job_unit_attempts_outcome_check
  CHECK (outcome IN ('done', 'failed', 'lost', 'released'));
UPDATE job_unit_attempts
   SET outcome = 'released', error = substr(error, length('released: ') + 1)
 WHERE outcome = 'lost' AND error LIKE 'released: %';

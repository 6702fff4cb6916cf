-- geolift schema, version 15: work in units claimed from the database (issue 17), so that any
-- number of `geolift worker` processes on any number of machines (Slurm array tasks) share one
-- job. A job is one command over many units (the images of `geolift context`); a worker claims a
-- unit with FOR UPDATE SKIP LOCKED and holds it by a lease it renews; a worker that stops
-- renewing (killed, its node lost) loses the unit to the next claim once the lease has expired.
-- `attempts` numbers the claims: a worker completes its unit only while the unit is still running
-- under its own attempt, so a unit is completed once whatever the workers do.
CREATE TABLE jobs (
  id serial PRIMARY KEY,
  kind text NOT NULL CHECK (kind IN ('context', 'index', 'resection', 'lift')),
  arguments jsonb NOT NULL,              -- the command's options (out folder, outputs, ...)
  -- A unit whose worker lost its lease this many times is failed instead of claimed again (a unit
  -- that kills every worker that takes it must not go round the cluster for ever).
  max_lost_leases integer NOT NULL DEFAULT 3 CHECK (max_lost_leases > 0),
  created_at timestamptz NOT NULL DEFAULT now()
);

CREATE TABLE job_units (
  id bigserial PRIMARY KEY,
  job_id integer NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
  key text NOT NULL,                     -- what the unit is: the output folder of an image
  arguments jsonb NOT NULL DEFAULT '{}', -- the unit's own inputs (posed image id, name)
  state text NOT NULL DEFAULT 'queued' CHECK (state IN ('queued', 'running', 'done', 'failed')),
  attempts integer NOT NULL DEFAULT 0,   -- claims so far; the current claim's number
  lost_leases integer NOT NULL DEFAULT 0,-- claims whose lease expired (reset by jobs retry)
  worker text,                           -- host:pid of the current or last claim
  lease_expires timestamptz,             -- while running
  error text,                            -- why it failed
  claimed_at timestamptz,                -- the current or last claim
  finished_at timestamptz,
  seconds double precision,              -- the completing attempt's work, claim to completion
  UNIQUE (job_id, key),
  CHECK ((state = 'running') = (lease_expires IS NOT NULL)),
  CHECK ((state = 'failed') = (error IS NOT NULL))
);
-- The claim's scan: the units that may be claimed, in order.
CREATE INDEX job_units_open ON job_units (job_id, id) WHERE state IN ('queued', 'running');

-- Every claim of a unit and how it ended: done (the one completion), failed, or lost (its lease
-- expired and another claim took the unit over). NULL while it runs.
CREATE TABLE job_unit_attempts (
  unit_id bigint NOT NULL REFERENCES job_units (id) ON DELETE CASCADE,
  attempt integer NOT NULL,
  worker text NOT NULL,
  started_at timestamptz NOT NULL DEFAULT now(),
  finished_at timestamptz,
  outcome text CHECK (outcome IN ('done', 'failed', 'lost')),
  error text,
  PRIMARY KEY (unit_id, attempt)
);
-- At most one completion per unit, whatever happens: the database itself refuses a second.
CREATE UNIQUE INDEX job_unit_attempts_one_done ON job_unit_attempts (unit_id) WHERE outcome = 'done';

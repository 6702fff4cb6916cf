-- geolift schema, version 12: geolift_reader, the role `geolift serve` (issue 14) works as. It can
-- read every table and view of the schema and change nothing; the server also runs every
-- transaction READ ONLY. Roles belong to the cluster, not the database: the role is made once,
-- by a user who may make roles, and each database grants it its reading rights. A user who may
-- not make roles gets a NOTICE, and the server then relies on read-only transactions alone.
DO $$
BEGIN
  IF NOT EXISTS (SELECT 1 FROM pg_roles WHERE rolname = 'geolift_reader') THEN
    IF NOT (SELECT rolsuper OR rolcreaterole FROM pg_roles WHERE rolname = current_user) THEN
      RAISE NOTICE 'geolift: % may not create roles; geolift serve will read in read-only '
                   'transactions without the role geolift_reader', current_user;
      RETURN;
    END IF;
    CREATE ROLE geolift_reader NOLOGIN;
  END IF;
  IF NOT pg_has_role(current_user, 'geolift_reader', 'MEMBER') THEN
    EXECUTE format('GRANT geolift_reader TO %I', current_user);
  END IF;
  GRANT USAGE ON SCHEMA geolift TO geolift_reader;
  GRANT SELECT ON ALL TABLES IN SCHEMA geolift TO geolift_reader;
  ALTER DEFAULT PRIVILEGES IN SCHEMA geolift GRANT SELECT ON TABLES TO geolift_reader;
END
$$;

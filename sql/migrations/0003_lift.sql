-- geolift schema, version 3: the lifted model (one mesh per feature), manual corrections that
-- survive re-lifting and re-ingest, and a record of each lift.

-- One mesh per lifted feature, replaced atomically by each lift: triangles as a PolyhedralSurface Z
-- in the project CRS (buildings: one closed shell, outward), and per triangle what it is
-- (triangle_kinds: one byte each, 0 ground, 1 roof, 2 wall, 3 floor, 4 riser, 5 tread). `elevated`
-- surfaces (bridge decks) stand on their own above the stitched ground.
CREATE TABLE meshes (
  feature_id bigint PRIMARY KEY REFERENCES features (id) ON DELETE CASCADE,
  label_id smallint NOT NULL REFERENCES labels (id),
  rule text NOT NULL,
  height_source text NOT NULL,
  height_points integer,
  roof_height_m double precision,
  base_height_m double precision,
  solid boolean NOT NULL,
  elevated boolean NOT NULL DEFAULT false,
  triangle_count integer NOT NULL,
  triangle_kinds bytea NOT NULL,
  geom geometry(PolyhedralSurfaceZ) NOT NULL,
  lifted_at timestamptz NOT NULL DEFAULT now()
);
CREATE INDEX meshes_geom_idx ON meshes USING gist (geom);

-- Corrections by hand (geolift lift set), keyed by what identifies a feature across re-ingests:
-- its layer, source file and source id.
CREATE TABLE lift_overrides (
  id serial PRIMARY KEY,
  layer_name text NOT NULL,
  source_path text NOT NULL,
  source_id text NOT NULL,
  height_m double precision,
  base_m double precision,
  rule text,
  created_at timestamptz NOT NULL DEFAULT now(),
  UNIQUE (layer_name, source_path, source_id)
);

CREATE TABLE lift_runs (
  id serial PRIMARY KEY,
  rules_source text NOT NULL,
  rules_yaml text NOT NULL,
  report jsonb NOT NULL,
  created_at timestamptz NOT NULL DEFAULT now()
);

DO $$
DECLARE
  project_srid integer;
BEGIN
  SELECT srid INTO project_srid FROM project WHERE id = 1;
  IF project_srid IS NOT NULL THEN
    EXECUTE format('ALTER TABLE meshes ALTER COLUMN geom TYPE geometry(PolyhedralSurfaceZ, %s) USING ST_SetSRID(geom, %s)',
                   project_srid, project_srid);
  END IF;
END $$;

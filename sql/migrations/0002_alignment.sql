-- geolift schema, version 2: alignments of reconstructions to the map, posed images, and the
-- map-frame position of SfM points.

-- A similarity per alignment: x_map = scale * R * x_sfm + t, x_map in project CRS coordinates, R
-- row-major. One current alignment per reconstruction; earlier ones stay as history.
CREATE TABLE alignments (
  id serial PRIMARY KEY,
  recon_id integer NOT NULL REFERENCES reconstructions (id) ON DELETE CASCADE,
  method text NOT NULL,
  scale double precision NOT NULL CHECK (scale > 0),
  rotation double precision[] NOT NULL CHECK (cardinality(rotation) = 9),
  translation double precision[] NOT NULL CHECK (cardinality(translation) = 3),
  rms_m double precision,
  report jsonb NOT NULL DEFAULT '{}',
  is_current boolean NOT NULL DEFAULT true,
  created_at timestamptz NOT NULL DEFAULT now()
);
CREATE UNIQUE INDEX alignments_current_idx ON alignments (recon_id) WHERE is_current;

-- Images with intrinsics and a pose in the map frame, from an aligned reconstruction (source
-- 'sfm:NAME'), added by hand ('manual') or resectioned later ('resection'). The pose is stored as
-- cam_from_local: x_cam = R(q) * (x_map - project origin) + t, doubles; `center` is the camera
-- centre in project CRS coordinates for spatial queries.
CREATE TABLE posed_images (
  id serial PRIMARY KEY,
  name text NOT NULL,
  source text NOT NULL,
  recon_id integer REFERENCES reconstructions (id) ON DELETE CASCADE,
  image_id bigint,
  alignment_id integer REFERENCES alignments (id) ON DELETE CASCADE,
  model text NOT NULL,
  width integer NOT NULL CHECK (width > 0),
  height integer NOT NULL CHECK (height > 0),
  params double precision[] NOT NULL,
  qw double precision NOT NULL,
  qx double precision NOT NULL,
  qy double precision NOT NULL,
  qz double precision NOT NULL,
  tx double precision NOT NULL,
  ty double precision NOT NULL,
  tz double precision NOT NULL,
  center geometry(PointZ) NOT NULL,
  created_at timestamptz NOT NULL DEFAULT now(),
  UNIQUE (source, name)
);
CREATE INDEX posed_images_center_idx ON posed_images USING gist (center);
CREATE INDEX posed_images_name_idx ON posed_images (name);

-- The map-frame position of each point: set for SfM points when their reconstruction is aligned
-- (and GiST-indexed then). NULL for clouds ingested in map coordinates: their x, y, z are already
-- map coordinates.
ALTER TABLE sfm_points ADD COLUMN geom geometry(PointZ);

-- Databases whose project exists already get the typed columns now.
DO $$
DECLARE
  project_srid integer;
BEGIN
  SELECT srid INTO project_srid FROM project WHERE id = 1;
  IF project_srid IS NOT NULL THEN
    EXECUTE format('ALTER TABLE sfm_points ALTER COLUMN geom TYPE geometry(PointZ, %s) USING ST_SetSRID(geom, %s)',
                   project_srid, project_srid);
    EXECUTE format('ALTER TABLE posed_images ALTER COLUMN center TYPE geometry(PointZ, %s) USING ST_SetSRID(center, %s)',
                   project_srid, project_srid);
  END IF;
END $$;

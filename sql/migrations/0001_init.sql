-- geolift schema, version 1: the project, labels, GIS layers and features, SfM reconstructions.
-- Applied by geolift inside one transaction with search_path = geolift, public; recorded in
-- geolift.schema_version. See docs/schema.md for what each column means.

CREATE EXTENSION IF NOT EXISTS postgis;

-- The project: one per database. Its CRS (a projected, metric CRS) is set by `geolift init --crs`
-- or by the first ingested layer; the origin is a point near the site that later stages subtract so
-- that float-precision consumers (Embree) see small coordinates. It is set from the first data
-- ingested (the centre of its extent, rounded to 100 m) unless `geolift init --origin` gives it.
CREATE TABLE project (
  id smallint PRIMARY KEY DEFAULT 1 CHECK (id = 1),
  crs text NOT NULL,
  srid integer NOT NULL,
  origin_x double precision,
  origin_y double precision,
  origin_z double precision,
  created_at timestamptz NOT NULL DEFAULT now()
);

CREATE TABLE labels (
  id smallint PRIMARY KEY,
  name text NOT NULL UNIQUE,
  color_r smallint NOT NULL,
  color_g smallint NOT NULL,
  color_b smallint NOT NULL,
  canonical boolean NOT NULL DEFAULT false
);
INSERT INTO labels (id, name, color_r, color_g, color_b, canonical) VALUES
  (0, 'unknown', 0, 0, 0, true),
  (1, 'building', 128, 0, 0, true),
  (2, 'plants', 0, 128, 0, true),
  (3, 'pavement', 128, 64, 128, true),
  (4, 'water', 0, 0, 255, true),
  (5, 'sky', 0, 255, 255, true);

-- One row per ingested vector layer (a file may hold several).
CREATE TABLE layers (
  id serial PRIMARY KEY,
  name text NOT NULL,
  source_path text NOT NULL,
  source_driver text NOT NULL,
  content_hash text NOT NULL,
  source_crs text NOT NULL,
  feature_count integer NOT NULL,
  skipped_count integer NOT NULL DEFAULT 0,
  repaired_count integer NOT NULL DEFAULT 0,
  unmapped_count integer NOT NULL DEFAULT 0,
  options jsonb NOT NULL DEFAULT '{}',
  ingested_at timestamptz NOT NULL DEFAULT now(),
  UNIQUE (content_hash, name)
);

-- Map features: polygons in the project CRS. The geometry column gets its SRID when the project CRS
-- is set (geolift init), so that QGIS and other clients see a typed, registered column.
CREATE TABLE features (
  id bigserial PRIMARY KEY,
  layer_id integer NOT NULL REFERENCES layers (id) ON DELETE CASCADE,
  source_id text NOT NULL,
  label_id smallint NOT NULL REFERENCES labels (id),
  source_label text,
  height_m double precision,
  attributes jsonb NOT NULL DEFAULT '{}',
  geom geometry(MultiPolygon) NOT NULL,
  UNIQUE (layer_id, source_id)
);
CREATE INDEX features_geom_idx ON features USING gist (geom);
CREATE INDEX features_label_idx ON features (label_id);

-- SfM reconstructions and point clouds. Points of a cloud given with --crs are in that CRS
-- (`crs` is set); otherwise they are in the reconstruction's own frame until it is aligned.
CREATE TABLE reconstructions (
  id serial PRIMARY KEY,
  name text NOT NULL UNIQUE,
  format text NOT NULL,
  source_path text NOT NULL,
  content_hash text NOT NULL,
  crs text,
  reference_lat double precision,
  reference_lon double precision,
  reference_alt double precision,
  camera_count integer NOT NULL DEFAULT 0,
  image_count integer NOT NULL DEFAULT 0,
  point_count bigint NOT NULL DEFAULT 0,
  observation_count bigint NOT NULL DEFAULT 0,
  min_x double precision, min_y double precision, min_z double precision,
  max_x double precision, max_y double precision, max_z double precision,
  metadata jsonb NOT NULL DEFAULT '{}',
  ingested_at timestamptz NOT NULL DEFAULT now()
);
CREATE INDEX reconstructions_hash_idx ON reconstructions (content_hash);

CREATE TABLE sfm_cameras (
  recon_id integer NOT NULL REFERENCES reconstructions (id) ON DELETE CASCADE,
  camera_id bigint NOT NULL,
  model text NOT NULL,
  width integer,
  height integer,
  params double precision[] NOT NULL,
  PRIMARY KEY (recon_id, camera_id)
);

-- Registered images: cam_from_world as a unit quaternion (qw, qx, qy, qz) and a translation, COLMAP's
-- convention (x_cam = R(q) * x_world + t; camera x right, y down, z forward).
CREATE TABLE sfm_images (
  recon_id integer NOT NULL,
  image_id bigint NOT NULL,
  name text NOT NULL,
  camera_id bigint NOT NULL,
  qw double precision NOT NULL,
  qx double precision NOT NULL,
  qy double precision NOT NULL,
  qz double precision NOT NULL,
  tx double precision NOT NULL,
  ty double precision NOT NULL,
  tz double precision NOT NULL,
  gps_lat double precision,
  gps_lon double precision,
  gps_alt double precision,
  PRIMARY KEY (recon_id, image_id),
  FOREIGN KEY (recon_id, camera_id) REFERENCES sfm_cameras (recon_id, camera_id) ON DELETE CASCADE
);

-- Points and observations are partitioned by reconstruction: each ingest bulk-loads a fresh partition
-- (fast, and dropped whole when the reconstruction is replaced or deleted). Colour is packed as
-- 0xRRGGBB (rgb >> 16 & 255 is red) to keep rows narrow: millions of them are loaded per second.
CREATE TABLE sfm_points (
  recon_id integer NOT NULL,
  point_id bigint NOT NULL,
  x double precision NOT NULL,
  y double precision NOT NULL,
  z double precision NOT NULL,
  rgb integer,
  error real,
  track_length integer NOT NULL DEFAULT 0,
  classification smallint,
  intensity integer
) PARTITION BY LIST (recon_id);

-- One row per 2D observation of a 3D point (the tracks): pixel coordinates in COLMAP's convention
-- (origin at the top-left corner of the top-left pixel).
CREATE TABLE sfm_observations (
  recon_id integer NOT NULL,
  image_id bigint NOT NULL,
  point2d_idx integer NOT NULL,
  x_px double precision NOT NULL,
  y_px double precision NOT NULL,
  point_id bigint NOT NULL
) PARTITION BY LIST (recon_id);

-- Deleting a reconstruction (by geolift or by hand) drops its partitions.
CREATE FUNCTION drop_reconstruction_partitions() RETURNS trigger
LANGUAGE plpgsql AS $$
BEGIN
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'sfm_points_' || OLD.id);
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'sfm_observations_' || OLD.id);
  RETURN OLD;
END $$;
CREATE TRIGGER reconstructions_drop_partitions AFTER DELETE ON reconstructions
  FOR EACH ROW EXECUTE FUNCTION drop_reconstruction_partitions();

-- geolift schema, version 4: point clouds in map coordinates (lidar) are stored in patches of up to
-- 200 points, one row each, instead of a row per point. Storing and reading 850,000 lidar points
-- as rows took the server most of a second; as patches it takes a fraction of that. SfM points
-- stay one row per point (sfm_point_rows, formerly the table sfm_points: they get a map-frame
-- geometry when aligned). The view sfm_points still gives one row per point for both.

ALTER TABLE sfm_points RENAME TO sfm_point_rows;

-- How a reconstruction's points are stored.
ALTER TABLE reconstructions ADD COLUMN point_storage text NOT NULL DEFAULT 'rows'
  CHECK (point_storage IN ('rows', 'patches'));

-- A patch: points first_point_id, first_point_id + 1, ... of a cloud, in file order. xyz is the
-- WKB (little-endian, no SRID) of a MultiPoint Z in project CRS coordinates, which PostGIS reads
-- (ST_GeomFromWKB); classification holds a byte per point, intensity two (little-endian) and rgb
-- three (red, green, blue); NULL where the file has no such attribute. min_x .. max_y is the
-- patch's 2D bounding box, GiST-indexed as ST_MakeEnvelope(min_x, min_y, max_x, max_y, srid) once
-- the project has a CRS, to find the patches under a polygon. (Plain numbers: a geometry column
-- made the server's COPY of the patches twice as slow.)
CREATE TABLE point_patches (
  recon_id integer NOT NULL,
  patch integer NOT NULL,
  first_point_id bigint NOT NULL,
  point_count integer NOT NULL CHECK (point_count > 0),
  min_x double precision NOT NULL,
  min_y double precision NOT NULL,
  max_x double precision NOT NULL,
  max_y double precision NOT NULL,
  xyz bytea NOT NULL,
  classification bytea,
  intensity bytea,
  rgb bytea
) PARTITION BY LIST (recon_id);
-- Patches are small enough for a page: no TOAST, no compression.
ALTER TABLE point_patches ALTER COLUMN xyz SET STORAGE PLAIN,
  ALTER COLUMN classification SET STORAGE PLAIN, ALTER COLUMN intensity SET STORAGE PLAIN,
  ALTER COLUMN rgb SET STORAGE PLAIN;

-- Meshes are compressed by lz4 instead of pglz, which took 40% of the server's time when a lift
-- stores them (where the server has lz4: Debian's has).
DO $$
BEGIN
  IF current_setting('server_version_num')::integer >= 140000 THEN  -- SET COMPRESSION is 14+
    EXECUTE 'ALTER TABLE meshes ALTER COLUMN geom SET COMPRESSION lz4, '
            'ALTER COLUMN triangle_kinds SET COMPRESSION lz4';
  END IF;
EXCEPTION WHEN feature_not_supported THEN
  RAISE NOTICE 'lz4 is not available: meshes stay compressed by pglz';
END $$;

-- One row per point, whatever the storage: the point rows as they are, and every patch unpacked.
CREATE FUNCTION create_sfm_points_view() RETURNS void
LANGUAGE plpgsql AS $$
BEGIN
  CREATE OR REPLACE VIEW geolift.sfm_points AS
    SELECT recon_id, point_id, x, y, z, rgb, error, track_length, classification, intensity,
           geom::geometry AS geom
    FROM geolift.sfm_point_rows
    UNION ALL
    SELECT p.recon_id, p.first_point_id + d.k AS point_id, ST_X(d.geom) AS x, ST_Y(d.geom) AS y,
           ST_Z(d.geom) AS z,
           CASE WHEN p.rgb IS NOT NULL THEN
             (get_byte(p.rgb, 3 * d.k) << 16) | (get_byte(p.rgb, 3 * d.k + 1) << 8) |
             get_byte(p.rgb, 3 * d.k + 2) END AS rgb,
           NULL::real AS error, 0 AS track_length,
           CASE WHEN p.classification IS NOT NULL THEN
             get_byte(p.classification, d.k)::smallint END AS classification,
           CASE WHEN p.intensity IS NOT NULL THEN
             get_byte(p.intensity, 2 * d.k) | (get_byte(p.intensity, 2 * d.k + 1) << 8)
           END AS intensity,
           NULL::geometry AS geom
    FROM geolift.point_patches p
    CROSS JOIN LATERAL (SELECT dp.path[1] - 1 AS k, dp.geom
                        FROM ST_DumpPoints(ST_GeomFromWKB(p.xyz)) dp) d;
END $$;
SELECT create_sfm_points_view();

-- Deleting a reconstruction (by geolift or by hand) drops its partitions.
CREATE OR REPLACE FUNCTION drop_reconstruction_partitions() RETURNS trigger
LANGUAGE plpgsql AS $$
BEGIN
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'sfm_points_' || OLD.id);
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'point_patches_' || OLD.id);
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'sfm_observations_' || OLD.id);
  RETURN OLD;
END $$;

-- Databases whose project exists already get the extent index now.
DO $$
DECLARE
  project_srid integer;
BEGIN
  SELECT srid INTO project_srid FROM project WHERE id = 1;
  IF project_srid IS NOT NULL THEN
    EXECUTE format('CREATE INDEX point_patches_extent_idx ON point_patches USING gist '
                   '(ST_MakeEnvelope(min_x, min_y, max_x, max_y, %s))', project_srid);
  END IF;
END $$;

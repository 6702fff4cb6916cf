-- geolift schema, version 13: SIFT descriptors of the reconstructions' 3D points (issue 15), what a
-- resection matches a query photo's SIFT against, so that it never reads the database images.
-- `geolift ingest sfm` takes them from a COLMAP model's database.db; `geolift features` computes
-- them with OpenCV on the images at the stored observations.
--
-- One descriptor per 3D point: the mean of the descriptors of its track (each byte rounded half
-- up), with the ids of the images whose descriptors went into it, so that a resection can keep to
-- the points seen from a cluster of cameras without reading sfm_observations.
--
-- Packed in blocks of up to 4,096 points (point_descriptors_<recon_id>), not a row per point: a
-- million points are 245 rows that load as a handful of memcpy's, where a row per point costs
-- 24 bytes of tuple header and a per-row parse on both sides for 128 bytes of payload.

CREATE TABLE point_descriptor_sets (
  recon_id integer PRIMARY KEY REFERENCES reconstructions (id) ON DELETE CASCADE,
  source text NOT NULL CHECK (source IN ('colmap-database', 'opencv-sift')),
  source_path text NOT NULL,       -- the database.db, or the image folder
  aggregate text NOT NULL CHECK (aggregate IN ('mean')),
  point_count bigint NOT NULL,      -- points with a descriptor
  descriptor_count bigint NOT NULL, -- track elements averaged into them
  options jsonb NOT NULL DEFAULT '{}',
  created_at timestamptz NOT NULL DEFAULT now()
);

-- Written whole, by one COPY into a partition made in the same transaction; little-endian arrays.
CREATE TABLE point_descriptors (
  recon_id integer NOT NULL,
  block integer NOT NULL,           -- 0, 1, 2, ... in point id order
  point_count integer NOT NULL,     -- n, at most 4096
  first_point_id bigint NOT NULL,   -- the block's smallest and largest point id
  last_point_id bigint NOT NULL,
  point_ids bytea NOT NULL,         -- n int64, ascending
  descriptors bytea NOT NULL,       -- n x 128 uint8, row-major
  track_ends bytea NOT NULL,        -- n uint32: point i's images are track_images[end(i-1), end(i))
  track_images bytea NOT NULL       -- uint32 image ids (sfm_images.image_id), ascending per point
) PARTITION BY LIST (recon_id);
-- SIFT bytes barely compress, and decompressing would cost more than reading them: out of line,
-- uncompressed.
ALTER TABLE point_descriptors ALTER COLUMN point_ids SET STORAGE EXTERNAL;
ALTER TABLE point_descriptors ALTER COLUMN descriptors SET STORAGE EXTERNAL;
ALTER TABLE point_descriptors ALTER COLUMN track_ends SET STORAGE EXTERNAL;
ALTER TABLE point_descriptors ALTER COLUMN track_images SET STORAGE EXTERNAL;

-- The little-endian integer of `width` bytes at byte `at` of `b` (0-based), for reading blocks in
-- SQL.
CREATE FUNCTION bytea_le_int(b bytea, at integer, width integer) RETURNS bigint
LANGUAGE sql IMMUTABLE STRICT AS $$
  SELECT sum(get_byte(b, at + i)::bigint << (8 * i))::bigint FROM generate_series(0, width - 1) i
$$;

-- point_descriptor(recon, point): the stored descriptor (128 bytes) of a point and the images
-- whose descriptors went into it; no row when the point has none. For looking, not for loading
-- (a resection reads the blocks whole).
CREATE FUNCTION point_descriptor(recon integer, point bigint)
RETURNS TABLE (descriptor bytea, images bigint[])
LANGUAGE plpgsql STABLE AS $$
DECLARE
  b record;
  lo integer;
  hi integer;
  mid integer;
  id bigint;
  first_image integer;
BEGIN
  SELECT d.point_count, d.point_ids, d.descriptors, d.track_ends, d.track_images INTO b
  FROM geolift.point_descriptors d
  WHERE d.recon_id = recon AND point BETWEEN d.first_point_id AND d.last_point_id;
  IF NOT FOUND THEN
    RETURN;
  END IF;
  lo := 0;
  hi := b.point_count - 1;
  WHILE lo <= hi LOOP
    mid := (lo + hi) / 2;
    id := geolift.bytea_le_int(b.point_ids, 8 * mid, 8);
    IF id = point THEN
      first_image := CASE WHEN mid = 0 THEN 0
                          ELSE geolift.bytea_le_int(b.track_ends, 4 * (mid - 1), 4) END;
      RETURN QUERY SELECT substr(b.descriptors, 128 * mid + 1, 128),
        ARRAY(SELECT geolift.bytea_le_int(b.track_images, 4 * j, 4)
              FROM generate_series(first_image,
                                   geolift.bytea_le_int(b.track_ends, 4 * mid, 4)::integer - 1) j
              ORDER BY j);
      RETURN;
    ELSIF id < point THEN
      lo := mid + 1;
    ELSE
      hi := mid - 1;
    END IF;
  END LOOP;
END $$;

-- Deleting a reconstruction drops its partitions, this one too.
CREATE OR REPLACE FUNCTION drop_reconstruction_partitions() RETURNS trigger
LANGUAGE plpgsql AS $$
BEGIN
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'sfm_points_' || OLD.id);
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'point_patches_' || OLD.id);
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'point_patch_classes_' || OLD.id);
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'sfm_observations_' || OLD.id);
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'point_descriptors_' || OLD.id);
  RETURN OLD;
END $$;

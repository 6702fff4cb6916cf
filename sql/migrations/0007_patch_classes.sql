-- geolift schema, version 7: the classes geolift gives a cloud stored in patches live beside the
-- patches, in point_patch_classes, and point_patches keeps the classes the cloud came with, as
-- ingested. Writing geolift's classes into point_patches meant a new copy of the partition: the
-- 640,510 points of an AHN3 crop carry 19 MB of coordinates and 0.6 MB of classes, and rewriting
-- them was a third of `geolift classify`'s time. Now a classification writes only its classes.
--
-- For patches, then: sfm_points.classification is geolift's class where geolift classified the
-- cloud, the source's otherwise; sfm_points.source_classification is the source's class where
-- geolift's replaces it (NULL otherwise), as before. point_patches.source_classification (0006)
-- is gone: the source's classes never move.

-- Partitioned by reconstruction like the points (point_patch_classes_<recon_id>): a classification
-- writes a fresh partition in its transaction and swaps it in, which writes no WAL and leaves no
-- dead rows. No key: a partition is written whole, one row per patch, by one COPY.
CREATE TABLE point_patch_classes (
  recon_id integer NOT NULL,
  patch integer NOT NULL,
  classification bytea NOT NULL  -- a byte per point of the patch (ASPRS code)
) PARTITION BY LIST (recon_id);
ALTER TABLE point_patch_classes ALTER COLUMN classification SET STORAGE PLAIN;

-- Deleting a reconstruction drops its partitions, this one too.
CREATE OR REPLACE FUNCTION drop_reconstruction_partitions() RETURNS trigger
LANGUAGE plpgsql AS $$
BEGIN
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'sfm_points_' || OLD.id);
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'point_patches_' || OLD.id);
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'point_patch_classes_' || OLD.id);
  EXECUTE format('DROP TABLE IF EXISTS geolift.%I', 'sfm_observations_' || OLD.id);
  RETURN OLD;
END $$;

-- Clouds geolift has classified already: their classes move here, the source's go back.
DO $$
DECLARE
  r integer;
BEGIN
  FOR r IN SELECT DISTINCT p.recon_id FROM point_patches p
           WHERE EXISTS (SELECT 1 FROM point_classifications c
                         WHERE c.recon_id = p.recon_id AND c.is_current)
  LOOP
    EXECUTE format('CREATE TABLE geolift.%I PARTITION OF geolift.point_patch_classes '
                   'FOR VALUES IN (%s)', 'point_patch_classes_' || r, r);
    INSERT INTO point_patch_classes (recon_id, patch, classification)
      SELECT recon_id, patch, classification FROM point_patches
      WHERE recon_id = r AND classification IS NOT NULL ORDER BY patch;
    UPDATE point_patches SET classification = source_classification WHERE recon_id = r;
  END LOOP;
END $$;

CREATE OR REPLACE FUNCTION create_sfm_points_view() RETURNS void
LANGUAGE plpgsql AS $$
BEGIN
  CREATE OR REPLACE VIEW geolift.sfm_points AS
    SELECT recon_id, point_id, x, y, z, rgb, error, track_length, classification, intensity,
           geom::geometry AS geom, source_classification
    FROM geolift.sfm_point_rows
    UNION ALL
    SELECT p.recon_id, p.first_point_id + d.k AS point_id, ST_X(d.geom) AS x, ST_Y(d.geom) AS y,
           ST_Z(d.geom) AS z,
           CASE WHEN p.rgb IS NOT NULL THEN
             (get_byte(p.rgb, 3 * d.k) << 16) | (get_byte(p.rgb, 3 * d.k + 1) << 8) |
             get_byte(p.rgb, 3 * d.k + 2) END AS rgb,
           NULL::real AS error, 0 AS track_length,
           CASE WHEN c.classification IS NOT NULL THEN get_byte(c.classification, d.k)::smallint
                WHEN p.classification IS NOT NULL THEN get_byte(p.classification, d.k)::smallint
           END AS classification,
           CASE WHEN p.intensity IS NOT NULL THEN
             get_byte(p.intensity, 2 * d.k) | (get_byte(p.intensity, 2 * d.k + 1) << 8)
           END AS intensity,
           NULL::geometry AS geom,
           CASE WHEN c.classification IS NOT NULL AND p.classification IS NOT NULL THEN
             get_byte(p.classification, d.k)::smallint END AS source_classification
    FROM geolift.point_patches p
    LEFT JOIN geolift.point_patch_classes c ON c.recon_id = p.recon_id AND c.patch = p.patch
    CROSS JOIN LATERAL (SELECT dp.path[1] - 1 AS k, dp.geom
                        FROM ST_DumpPoints(ST_GeomFromWKB(p.xyz)) dp) d;
END $$;
SELECT create_sfm_points_view();

ALTER TABLE point_patches DROP COLUMN source_classification;

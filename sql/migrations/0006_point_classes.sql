-- geolift schema, version 6: point classes made by geolift (`geolift classify`, and `geolift
-- align` for SfM points once they are in the map frame). The classes geolift writes go to the
-- column `classification` that the lift reads, for rows and patches alike; a cloud that came with
-- classes of its own (lidar) keeps them there unless reclassified, and the first reclassification
-- copies them to `source_classification` first, so that they are never lost. Each run is recorded
-- in point_classifications.

ALTER TABLE sfm_point_rows ADD COLUMN source_classification smallint;
ALTER TABLE point_patches ADD COLUMN source_classification bytea;
-- Like the other attributes of a patch: plain, no TOAST (a patch with every attribute still fits a
-- page: 9 + 200 x 29 bytes of points, 200 + 200 bytes of classes, 400 of intensity, 600 of rgb).
ALTER TABLE point_patches ALTER COLUMN source_classification SET STORAGE PLAIN;

-- A run of the classifier over a reconstruction's points: when, how (method and options) and
-- what came of it (report: classes per name, agreement_with_source, grid counts). One current run
-- per reconstruction; earlier ones stay as history.
CREATE TABLE point_classifications (
  id serial PRIMARY KEY,
  recon_id integer NOT NULL REFERENCES reconstructions (id) ON DELETE CASCADE,
  method text NOT NULL,
  options jsonb NOT NULL DEFAULT '{}',
  report jsonb NOT NULL DEFAULT '{}',
  source_saved boolean NOT NULL DEFAULT false,
  is_current boolean NOT NULL DEFAULT true,
  created_at timestamptz NOT NULL DEFAULT now()
);
CREATE UNIQUE INDEX point_classifications_current_idx ON point_classifications (recon_id)
  WHERE is_current;

-- The view of every point gets the source's classes too (a new last column).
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
           CASE WHEN p.classification IS NOT NULL THEN
             get_byte(p.classification, d.k)::smallint END AS classification,
           CASE WHEN p.intensity IS NOT NULL THEN
             get_byte(p.intensity, 2 * d.k) | (get_byte(p.intensity, 2 * d.k + 1) << 8)
           END AS intensity,
           NULL::geometry AS geom,
           CASE WHEN p.source_classification IS NOT NULL THEN
             get_byte(p.source_classification, d.k)::smallint END AS source_classification
    FROM geolift.point_patches p
    CROSS JOIN LATERAL (SELECT dp.path[1] - 1 AS k, dp.geom
                        FROM ST_DumpPoints(ST_GeomFromWKB(p.xyz)) dp) d;
END $$;
SELECT create_sfm_points_view();

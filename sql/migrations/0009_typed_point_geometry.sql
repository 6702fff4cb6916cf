-- geolift schema, version 9: every point readable by GIS tools (ogrinfo, QGIS) as typed geometry.
-- The view sfm_points had geom NULL for every point stored in patches (lidar) and for clouds
-- ingested in map coordinates, and its column was an untyped GEOMETRY with SRID 0 in
-- geometry_columns. Now geom is geometry(PointZ, <project SRID>) for every point that has a map
-- position: points of a cloud in map coordinates (crs set: its x, y, z) and aligned SfM points
-- (their map-frame geometry); NULL only for SfM points not aligned yet. The view
-- point_patch_geometries gives each patch as one typed MultiPointZ: a cloud of millions of points
-- draws much faster that way in QGIS. Both views are made again with the project's SRID when the
-- project CRS is set (sql/project.cc); before that their SRID is 0.

CREATE OR REPLACE FUNCTION create_sfm_points_view() RETURNS void
LANGUAGE plpgsql AS $fn$
DECLARE
  project_srid integer;
BEGIN
  SELECT p.srid INTO project_srid FROM geolift.project p WHERE p.id = 1;
  project_srid := coalesce(project_srid, 0);
  DROP VIEW IF EXISTS geolift.sfm_points;
  DROP VIEW IF EXISTS geolift.point_patch_geometries;
  -- project_srid is an integer from the project row, never user text.
  EXECUTE format($v$
    CREATE VIEW geolift.sfm_points AS
    SELECT r.recon_id, r.point_id, r.x, r.y, r.z, r.rgb, r.error, r.track_length, r.classification,
           r.intensity,
           ST_SetSRID(coalesce(r.geom::geometry,
                               CASE WHEN m.id IS NOT NULL THEN ST_MakePoint(r.x, r.y, r.z) END),
                      %1$s)::geometry(PointZ, %1$s) AS geom,
           r.source_classification
    FROM geolift.sfm_point_rows r
    LEFT JOIN geolift.reconstructions m ON m.id = r.recon_id AND m.crs IS NOT NULL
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
           ST_SetSRID(d.geom, %1$s)::geometry(PointZ, %1$s) AS geom,
           -- geolift's classes of patches are in point_patch_classes (migration 0007); the
           -- source's stay in point_patches
           CASE WHEN c.classification IS NOT NULL AND p.classification IS NOT NULL THEN
             get_byte(p.classification, d.k)::smallint END AS source_classification
    FROM geolift.point_patches p
    LEFT JOIN geolift.point_patch_classes c ON c.recon_id = p.recon_id AND c.patch = p.patch
    CROSS JOIN LATERAL (SELECT dp.path[1] - 1 AS k, dp.geom
                        FROM ST_DumpPoints(ST_GeomFromWKB(p.xyz)) dp) d
  $v$, project_srid);
  EXECUTE format($v$
    CREATE VIEW geolift.point_patch_geometries AS
    SELECT p.recon_id, p.patch, p.first_point_id, p.point_count,
           ST_GeomFromWKB(p.xyz, %1$s)::geometry(MultiPointZ, %1$s) AS geom
    FROM geolift.point_patches p
  $v$, project_srid);
END $fn$;
SELECT create_sfm_points_view();

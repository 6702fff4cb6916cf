-- Meshes compressed by lz4 (migration 0004 set it), for every project: changing a column's type
-- resets its compression, and project creation changes meshes.geom's type to set its SRID, so the
-- meshes of every project made since fell back to pglz. One function sets it; project creation
-- calls it again after the change.
CREATE FUNCTION compress_meshes_by_lz4() RETURNS void
LANGUAGE plpgsql AS $$
BEGIN
  IF current_setting('server_version_num')::integer >= 140000 THEN  -- SET COMPRESSION is 14+
    EXECUTE 'ALTER TABLE geolift.meshes ALTER COLUMN geom SET COMPRESSION lz4, '
            'ALTER COLUMN triangle_kinds SET COMPRESSION lz4';
  END IF;
EXCEPTION WHEN feature_not_supported THEN
  RAISE NOTICE 'lz4 is not available: meshes stay compressed by pglz';
END $$;
SELECT compress_meshes_by_lz4();

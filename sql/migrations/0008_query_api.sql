-- geolift schema, version 8: questions asked in SQL (issue 14). Views that name things, and
-- functions for region, camera and surface queries, each documented in docs/schema.md with an
-- example. Regions come in any SRID (0: the project's); 2D regions meet footprints, 3D regions
-- (with Z) meet the lifted meshes.

-- A region in the project CRS: SRID 0 taken as the project's, any other transformed.
CREATE FUNCTION to_project_srid(region geometry) RETURNS geometry
LANGUAGE plpgsql STABLE AS $$
DECLARE
  project_srid integer;
BEGIN
  SELECT srid INTO project_srid FROM geolift.project WHERE id = 1;
  IF project_srid IS NULL THEN
    RAISE EXCEPTION 'the project has no CRS yet: ingest a map first';
  END IF;
  IF region IS NULL THEN
    RAISE EXCEPTION 'the region is NULL';
  END IF;
  IF ST_SRID(region) = 0 THEN
    RETURN ST_SetSRID(region, project_srid);
  ELSIF ST_SRID(region) <> project_srid THEN
    RETURN ST_Transform(region, project_srid);
  END IF;
  RETURN region;
END $$;

-- Unknown label names are an error, not an empty answer (a typo should say so); true otherwise.
CREATE FUNCTION labels_known(names text[]) RETURNS boolean
LANGUAGE plpgsql STABLE AS $$
DECLARE
  unknown text;
BEGIN
  IF names IS NULL THEN
    RETURN true;
  END IF;
  SELECT string_agg(n, ', ') INTO unknown FROM unnest(names) n
  WHERE NOT EXISTS (SELECT 1 FROM geolift.labels l WHERE l.name = n);
  IF unknown IS NOT NULL THEN
    RAISE EXCEPTION 'unknown label(s): % (known: %)', unknown,
      (SELECT string_agg(name, ', ' ORDER BY id) FROM geolift.labels);
  END IF;
  RETURN true;
END $$;

-- features_in(region, labels): the features whose footprint (2D region) or lifted mesh (3D
-- region: ST_3DIntersects, or a building's solid holding the region) meets the region, optionally only those with one of the labels. A
-- plain SQL function, so that the planner inlines it and uses the GiST indexes (EXPLAIN shows
-- them).
CREATE FUNCTION features_in(region geometry, labels text[] DEFAULT NULL)
RETURNS TABLE (feature_id bigint, label text, layer text, source_id text)
LANGUAGE sql STABLE AS $$
  SELECT f.id, l.name, y.name, f.source_id
  FROM geolift.features f
  JOIN geolift.labels l ON l.id = f.label_id
  JOIN geolift.layers y ON y.id = f.layer_id
  WHERE ST_NDims(region) < 3 AND geolift.labels_known(labels)
    AND f.geom && geolift.to_project_srid(region)
    AND ST_Intersects(f.geom, geolift.to_project_srid(region))
    AND (labels IS NULL OR l.name = ANY (labels))
  UNION ALL
  SELECT f.id, l.name, y.name, f.source_id
  FROM geolift.meshes m
  JOIN geolift.features f ON f.id = m.feature_id
  JOIN geolift.labels l ON l.id = f.label_id
  JOIN geolift.layers y ON y.id = f.layer_id
  WHERE ST_NDims(region) >= 3 AND geolift.labels_known(labels)
    AND m.geom && geolift.to_project_srid(region)
    AND (ST_3DIntersects(m.geom, geolift.to_project_srid(region))
         -- a region wholly inside a building's solid (a prism from base to roof) meets no
         -- triangle of it, but meets the building
         OR (m.solid AND EXISTS (
               SELECT 1 FROM ST_DumpPoints(geolift.to_project_srid(region)) d
               WHERE ST_Z(d.geom) BETWEEN m.base_height_m AND m.roof_height_m
                 AND ST_Intersects(f.geom, ST_Force2D(d.geom)))))
    AND (labels IS NULL OR l.name = ANY (labels))
  ORDER BY 1
$$;

-- The posed image of a name (unique per source; a name that several sources use must be given as
-- SOURCE/NAME, e.g. 'sfm:campus/img_0001.jpg' or 'manual/cam1').
CREATE FUNCTION posed_image_id(image text) RETURNS integer
LANGUAGE plpgsql STABLE AS $$
DECLARE
  ids integer[];
BEGIN
  SELECT array_agg(id ORDER BY id) INTO ids FROM geolift.posed_images
  WHERE name = image OR source || '/' || name = image;
  IF ids IS NULL THEN
    RAISE EXCEPTION 'no posed image named %', image;
  ELSIF array_length(ids, 1) > 1 THEN
    RAISE EXCEPTION 'image name % is used by several sources (%): give it as SOURCE/NAME', image,
      (SELECT string_agg(source, ', ') FROM geolift.posed_images WHERE name = image);
  END IF;
  RETURN ids[1];
END $$;

-- A pixel (u, v) of a posed image at depth depth_m along its optical axis, in project CRS
-- coordinates: the pinhole part of the camera model (lens distortion is left out: the frustum of a
-- distorted camera is drawn through its undistorted corners).
CREATE FUNCTION image_point_at(p geolift.posed_images, u double precision, v double precision,
                               depth_m double precision) RETURNS geometry
LANGUAGE plpgsql STABLE AS $$
DECLARE
  fx double precision; fy double precision; cx double precision; cy double precision;
  xc double precision; yc double precision; zc double precision;
  w double precision := p.qw; x double precision := p.qx;
  y double precision := p.qy; z double precision := p.qz;
  n double precision;
  o record;
BEGIN
  IF p.model IN ('SIMPLE_PINHOLE', 'SIMPLE_RADIAL', 'RADIAL') THEN
    fx := p.params[1]; fy := p.params[1]; cx := p.params[2]; cy := p.params[3];
  ELSE  -- PINHOLE, OPENCV: fx, fy, cx, cy first
    fx := p.params[1]; fy := p.params[2]; cx := p.params[3]; cy := p.params[4];
  END IF;
  n := sqrt(w * w + x * x + y * y + z * z);
  w := w / n; x := x / n; y := y / n; z := z / n;
  -- x_cam - t, then R^T of it: the point in the local frame.
  xc := (u - cx) / fx * depth_m - p.tx;
  yc := (v - cy) / fy * depth_m - p.ty;
  zc := depth_m - p.tz;
  SELECT coalesce(origin_x, 0) AS ox, coalesce(origin_y, 0) AS oy, coalesce(origin_z, 0) AS oz,
         srid INTO o FROM geolift.project WHERE id = 1;
  RETURN ST_SetSRID(ST_MakePoint(
    (1 - 2 * (y * y + z * z)) * xc + 2 * (x * y + w * z) * yc + 2 * (x * z - w * y) * zc + o.ox,
    2 * (x * y - w * z) * xc + (1 - 2 * (x * x + z * z)) * yc + 2 * (y * z + w * x) * zc + o.oy,
    2 * (x * z + w * y) * xc + 2 * (y * z - w * x) * yc + (1 - 2 * (x * x + y * y)) * zc + o.oz),
    o.srid);
END $$;

CREATE FUNCTION check_far(far_m double precision) RETURNS void
LANGUAGE plpgsql IMMUTABLE AS $$
BEGIN
  IF far_m IS NULL OR NOT far_m > 0 OR far_m = 'Infinity'::double precision THEN
    RAISE EXCEPTION 'far_m must be a positive number of metres (got %)', far_m;
  END IF;
END $$;

-- The view volume of a posed image (see frustum).
CREATE FUNCTION frustum_of(p geolift.posed_images, far_m double precision) RETURNS geometry
LANGUAGE plpgsql STABLE AS $$
DECLARE
  c geometry; a geometry; b geometry; d geometry; e geometry;
BEGIN
  c := p.center;
  a := geolift.image_point_at(p, 0, 0, far_m);
  b := geolift.image_point_at(p, p.width, 0, far_m);
  d := geolift.image_point_at(p, p.width, p.height, far_m);
  e := geolift.image_point_at(p, 0, p.height, far_m);
  RETURN ST_SetSRID(ST_GeomFromText(format(
    'POLYHEDRALSURFACE Z (((%1$s, %2$s, %3$s, %1$s)), ((%1$s, %3$s, %4$s, %1$s)), '
    '((%1$s, %4$s, %5$s, %1$s)), ((%1$s, %5$s, %2$s, %1$s)), ((%2$s, %5$s, %4$s, %3$s, %2$s)))',
    concat_ws(' ', ST_X(c), ST_Y(c), ST_Z(c)), concat_ws(' ', ST_X(a), ST_Y(a), ST_Z(a)),
    concat_ws(' ', ST_X(b), ST_Y(b), ST_Z(b)), concat_ws(' ', ST_X(d), ST_Y(d), ST_Z(d)),
    concat_ws(' ', ST_X(e), ST_Y(e), ST_Z(e)))), ST_SRID(c));
END $$;

-- frustum(image, far_m): the camera's view volume, from its centre to the plane far_m in front of
-- it, as a closed PolyhedralSurface Z (four sides and the far face) in the project CRS.
CREATE FUNCTION frustum(image text, far_m double precision) RETURNS geometry
LANGUAGE plpgsql STABLE AS $$
DECLARE
  p geolift.posed_images;
BEGIN
  PERFORM geolift.check_far(far_m);
  SELECT * INTO p FROM geolift.posed_images WHERE id = geolift.posed_image_id(image);
  RETURN geolift.frustum_of(p, far_m);
END $$;

-- Whether a point lies inside a posed image's frustum (in front of it, within far_m, inside the
-- image's borders).
CREATE FUNCTION in_frustum(p geolift.posed_images, pt geometry, far_m double precision)
RETURNS boolean
LANGUAGE plpgsql STABLE AS $$
DECLARE
  fx double precision; fy double precision; cx double precision; cy double precision;
  w double precision := p.qw; x double precision := p.qx;
  y double precision := p.qy; z double precision := p.qz;
  n double precision;
  lx double precision; ly double precision; lz double precision;
  xc double precision; yc double precision; zc double precision;
  o record;
BEGIN
  IF p.model IN ('SIMPLE_PINHOLE', 'SIMPLE_RADIAL', 'RADIAL') THEN
    fx := p.params[1]; fy := p.params[1]; cx := p.params[2]; cy := p.params[3];
  ELSE
    fx := p.params[1]; fy := p.params[2]; cx := p.params[3]; cy := p.params[4];
  END IF;
  n := sqrt(w * w + x * x + y * y + z * z);
  w := w / n; x := x / n; y := y / n; z := z / n;
  SELECT coalesce(origin_x, 0) AS ox, coalesce(origin_y, 0) AS oy, coalesce(origin_z, 0) AS oz
    INTO o FROM geolift.project WHERE id = 1;
  lx := ST_X(pt) - o.ox; ly := ST_Y(pt) - o.oy; lz := coalesce(ST_Z(pt), 0) - o.oz;
  xc := (1 - 2 * (y * y + z * z)) * lx + 2 * (x * y - w * z) * ly + 2 * (x * z + w * y) * lz + p.tx;
  yc := 2 * (x * y + w * z) * lx + (1 - 2 * (x * x + z * z)) * ly + 2 * (y * z - w * x) * lz + p.ty;
  zc := 2 * (x * z - w * y) * lx + 2 * (y * z + w * x) * ly + (1 - 2 * (x * x + y * y)) * lz + p.tz;
  IF zc <= 0 OR zc > far_m THEN
    RETURN false;
  END IF;
  RETURN fx * xc / zc + cx BETWEEN 0 AND p.width AND fy * yc / zc + cy BETWEEN 0 AND p.height;
END $$;

-- images_viewing(region, far_m): the posed images whose frustum (to far_m, default 200 m) meets
-- the region; no ray casting, so occlusion is not considered (images_seeing is, from the
-- visibility). A 2D region meets the frustum's plan view; a 3D region meets its volume.
CREATE FUNCTION images_viewing(region geometry, far_m double precision DEFAULT 200)
RETURNS TABLE (image text, source text, distance_m double precision)
LANGUAGE plpgsql STABLE AS $$
DECLARE
  r geometry := geolift.to_project_srid(region);
BEGIN
  PERFORM geolift.check_far(far_m);
  RETURN QUERY
    SELECT p.name, p.source, ST_Distance(ST_Force2D(p.center), ST_Force2D(r))
    FROM geolift.posed_images p,
         LATERAL (SELECT geolift.frustum_of(p, far_m) AS f) v
    WHERE ST_DWithin(p.center, r, far_m)
      AND CASE WHEN ST_NDims(r) >= 3 THEN
            ST_3DIntersects(v.f, r)
            OR EXISTS (SELECT 1 FROM ST_DumpPoints(r) d WHERE geolift.in_frustum(p, d.geom, far_m))
          ELSE ST_Intersects(ST_ConvexHull(ST_Force2D(ST_Collect(ARRAY(
                 SELECT d.geom FROM ST_DumpPoints(v.f) d)))), r)
          END
    ORDER BY 3, p.source, p.name;
END $$;

-- features_in_view(image, far_m): the features whose lifted mesh is in the camera's frustum (to
-- far_m, default 200 m): meeting its sides or far face, or wholly inside it. No ray casting, so
-- occlusion is not considered (features_seen_by is, from the visibility).
CREATE FUNCTION features_in_view(image text, far_m double precision DEFAULT 200)
RETURNS TABLE (feature_id bigint, label text, layer text, source_id text, distance_m double precision)
LANGUAGE plpgsql STABLE AS $$
DECLARE
  p geolift.posed_images;
  f geometry;
  plan geometry;
BEGIN
  PERFORM geolift.check_far(far_m);
  SELECT * INTO p FROM geolift.posed_images WHERE id = geolift.posed_image_id(image);
  f := geolift.frustum_of(p, far_m);
  plan := ST_ConvexHull(ST_Force2D(ST_Collect(ARRAY(SELECT d.geom FROM ST_DumpPoints(f) d))));
  RETURN QUERY
    SELECT m.feature_id, l.name, y.name, x.source_id, ST_3DDistance(m.geom, p.center)
    FROM geolift.meshes m
    JOIN geolift.features x ON x.id = m.feature_id
    JOIN geolift.labels l ON l.id = m.label_id
    JOIN geolift.layers y ON y.id = x.layer_id
    WHERE m.geom && plan
      AND (ST_3DIntersects(m.geom, f)
           OR geolift.in_frustum(p, ST_StartPoint(ST_ExteriorRing(ST_GeometryN(m.geom, 1))), far_m))
    ORDER BY 5, 1;
END $$;

-- The height of a triangle (POLYGON Z of 3 corners) at (x, y), if (x, y) lies in its plan view and
-- the triangle is not vertical.
CREATE FUNCTION triangle_height_at(t geometry, x double precision, y double precision)
RETURNS double precision
LANGUAGE plpgsql IMMUTABLE AS $$
DECLARE
  ring geometry := ST_ExteriorRing(t);
  ax double precision := ST_X(ST_PointN(ring, 1)); ay double precision := ST_Y(ST_PointN(ring, 1));
  az double precision := ST_Z(ST_PointN(ring, 1));
  bx double precision := ST_X(ST_PointN(ring, 2)); by_ double precision := ST_Y(ST_PointN(ring, 2));
  bz double precision := ST_Z(ST_PointN(ring, 2));
  cx double precision := ST_X(ST_PointN(ring, 3)); cy double precision := ST_Y(ST_PointN(ring, 3));
  cz double precision := ST_Z(ST_PointN(ring, 3));
  det double precision;
  l1 double precision; l2 double precision;
BEGIN
  det := (by_ - cy) * (ax - cx) + (cx - bx) * (ay - cy);
  IF abs(det) < 1e-12 THEN
    RETURN NULL;  -- a wall: no height of its own at a point
  END IF;
  l1 := ((by_ - cy) * (x - cx) + (cx - bx) * (y - cy)) / det;
  l2 := ((cy - ay) * (x - cx) + (ax - cx) * (y - cy)) / det;
  IF l1 < -1e-9 OR l2 < -1e-9 OR l1 + l2 > 1 + 1e-9 THEN
    RETURN NULL;
  END IF;
  RETURN l1 * az + l2 * bz + (1 - l1 - l2) * cz;
END $$;

-- surface_at(x, y [, srid]): the model's top surface at a map point (srid: of x and y; default the
-- project's): its height, label and feature. No row where nothing is lifted.
CREATE FUNCTION surface_at(x double precision, y double precision, srid integer DEFAULT 0)
RETURNS TABLE (height_m double precision, label text, feature_id bigint)
LANGUAGE plpgsql STABLE AS $$
DECLARE
  pt geometry := geolift.to_project_srid(ST_SetSRID(ST_MakePoint(x, y), srid));
  px double precision := ST_X(pt);
  py double precision := ST_Y(pt);
BEGIN
  RETURN QUERY
    SELECT h.z, l.name, m.feature_id
    FROM geolift.meshes m
    JOIN geolift.labels l ON l.id = m.label_id
    CROSS JOIN LATERAL (
      SELECT max(geolift.triangle_height_at(t.geom, px, py)) AS z
      FROM ST_Dump(m.geom) t
      WHERE t.geom && pt) h
    WHERE m.geom && pt AND h.z IS NOT NULL
    ORDER BY h.z DESC, m.feature_id
    LIMIT 1;
END $$;

-- Views that name things, each with a typed, SRID-carrying geometry column (registered in
-- geometry_columns once the project has a CRS). Made again when the project CRS types the
-- columns (sql/project.cc).
CREATE FUNCTION create_named_views() RETURNS void
LANGUAGE plpgsql AS $$
BEGIN
  CREATE OR REPLACE VIEW geolift.features_named AS
    SELECT f.id AS feature_id, l.name AS label, y.name AS layer, f.source_id, f.source_label,
           f.height_m, f.attributes, f.geom
    FROM geolift.features f
    JOIN geolift.labels l ON l.id = f.label_id
    JOIN geolift.layers y ON y.id = f.layer_id;
  CREATE OR REPLACE VIEW geolift.meshes_named AS
    SELECT m.feature_id, l.name AS label, y.name AS layer, f.source_id, m.rule, m.height_source,
           m.roof_height_m, m.base_height_m, m.solid, m.triangle_count, m.geom
    FROM geolift.meshes m
    JOIN geolift.features f ON f.id = m.feature_id
    JOIN geolift.labels l ON l.id = m.label_id
    JOIN geolift.layers y ON y.id = f.layer_id;
  CREATE OR REPLACE VIEW geolift.posed_images_named AS
    SELECT p.id AS image_id, p.name, p.source, r.name AS reconstruction, p.model, p.width,
           p.height, p.center
    FROM geolift.posed_images p
    LEFT JOIN geolift.reconstructions r ON r.id = p.recon_id;
END $$;
SELECT create_named_views();

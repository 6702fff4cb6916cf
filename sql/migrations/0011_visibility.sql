-- geolift schema, version 11: what each posed image sees (issue 14), from the rays of `geolift
-- context` and `geolift index`: per image and feature, the pixels that hit the feature's mesh, their
-- share of the image and their nearest and median depth. Each image's rows are tied to the lift
-- run and the pose they were computed from (image_visibility_runs); the functions below serve only
-- rows of the current lift and pose, and say (a WARNING) how many images have none.

-- The pose and intrinsics of a posed image, as one key: visibility computed for another key is
-- stale.
CREATE FUNCTION pose_key(p posed_images) RETURNS text
LANGUAGE sql IMMUTABLE AS $$
  SELECT md5(concat_ws(' ', p.model, p.width, p.height, p.params::text, p.qw, p.qx, p.qy, p.qz,
                       p.tx, p.ty, p.tz))
$$;

CREATE TABLE image_visibility_runs (
  image_id integer PRIMARY KEY REFERENCES posed_images (id) ON DELETE CASCADE,
  lift_run_id integer NOT NULL REFERENCES lift_runs (id) ON DELETE CASCADE,
  pose_key text NOT NULL,
  pixels bigint NOT NULL,        -- of the image
  hit_pixels bigint NOT NULL,    -- that hit the model
  computed_at timestamptz NOT NULL DEFAULT now()
);

CREATE TABLE image_visibility (
  image_id integer NOT NULL REFERENCES image_visibility_runs (image_id) ON DELETE CASCADE,
  feature_id bigint NOT NULL REFERENCES features (id) ON DELETE CASCADE,
  pixels integer NOT NULL CHECK (pixels > 0),
  share double precision NOT NULL,    -- pixels / the image's pixels
  nearest_depth_m real NOT NULL,
  median_depth_m real NOT NULL,
  PRIMARY KEY (image_id, feature_id)
);
CREATE INDEX image_visibility_feature_idx ON image_visibility (feature_id);

-- The images whose visibility is current: computed from the latest lift run and the image's
-- present pose.
CREATE VIEW current_visibility_runs AS
  SELECT r.* FROM image_visibility_runs r JOIN posed_images p ON p.id = r.image_id
  WHERE r.lift_run_id = (SELECT max(id) FROM lift_runs) AND r.pose_key = pose_key(p);

CREATE FUNCTION warn_stale_visibility() RETURNS void
LANGUAGE plpgsql STABLE AS $$
DECLARE
  missing bigint;
BEGIN
  SELECT count(*) INTO missing FROM geolift.posed_images p
  WHERE NOT EXISTS (SELECT 1 FROM geolift.current_visibility_runs r WHERE r.image_id = p.id);
  IF missing > 0 THEN
    RAISE WARNING '% posed image(s) have no visibility for the current model and pose (left out): run geolift index --all', missing;
  END IF;
END $$;

-- images_seeing(feature, min_pixels): the posed images that see the feature (at least min_pixels
-- of them hit its mesh), most pixels first.
CREATE FUNCTION images_seeing(feature bigint, min_pixels integer DEFAULT 1)
RETURNS TABLE (image text, source text, pixels integer, share double precision,
               nearest_depth_m real, median_depth_m real)
LANGUAGE plpgsql STABLE AS $$
BEGIN
  IF NOT EXISTS (SELECT 1 FROM geolift.features WHERE id = feature) THEN
    RAISE EXCEPTION 'no feature %', feature;
  END IF;
  PERFORM geolift.warn_stale_visibility();
  RETURN QUERY
    SELECT p.name, p.source, v.pixels, v.share, v.nearest_depth_m, v.median_depth_m
    FROM geolift.image_visibility v
    JOIN geolift.current_visibility_runs r ON r.image_id = v.image_id
    JOIN geolift.posed_images p ON p.id = v.image_id
    WHERE v.feature_id = feature AND v.pixels >= min_pixels
    ORDER BY v.pixels DESC, p.source, p.name;
END $$;

-- features_seen_by(image): what an image sees, feature by feature, most pixels first. An image
-- without current visibility is an error that says what to run.
CREATE FUNCTION features_seen_by(image text)
RETURNS TABLE (feature_id bigint, label text, layer text, source_id text, pixels integer,
               share double precision, nearest_depth_m real, median_depth_m real)
LANGUAGE plpgsql STABLE AS $$
DECLARE
  img integer := geolift.posed_image_id(image);
BEGIN
  IF NOT EXISTS (SELECT 1 FROM geolift.current_visibility_runs r WHERE r.image_id = img) THEN
    RAISE EXCEPTION 'image % has no visibility for the current model and pose: run geolift index --images %', image, image;
  END IF;
  RETURN QUERY
    SELECT v.feature_id, l.name, y.name, f.source_id, v.pixels, v.share, v.nearest_depth_m,
           v.median_depth_m
    FROM geolift.image_visibility v
    JOIN geolift.features f ON f.id = v.feature_id
    JOIN geolift.labels l ON l.id = f.label_id
    JOIN geolift.layers y ON y.id = f.layer_id
    WHERE v.image_id = img
    ORDER BY v.pixels DESC, v.feature_id;
END $$;

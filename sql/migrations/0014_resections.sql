-- geolift schema, version 14: photos resectioned against a reconstruction (issue 15). A posed
-- photo is a posed image of source 'resection' (named by its file name); this table keeps how it
-- was posed (inliers, reprojection error, the camera cluster that won, every cluster's candidate
-- in `report`) and the photos that were refused, with the reason, so that a run over a folder of
-- thousands resumes where it stopped.
CREATE TABLE resections (
  id serial PRIMARY KEY,
  recon_id integer NOT NULL REFERENCES reconstructions (id) ON DELETE CASCADE,
  photo text NOT NULL,                 -- file name, the posed image's name
  photo_path text NOT NULL,            -- as given on the command line
  posed_image_id integer REFERENCES posed_images (id) ON DELETE CASCADE,
  status text NOT NULL CHECK (status IN ('posed', 'refused')),
  inliers integer,
  mean_error_px double precision,
  cluster integer,
  keypoints integer NOT NULL,
  reason text,                         -- why it was refused
  report jsonb NOT NULL,
  computed_at timestamptz NOT NULL DEFAULT now(),
  UNIQUE (recon_id, photo),
  CHECK ((status = 'posed') = (posed_image_id IS NOT NULL AND reason IS NULL))
);

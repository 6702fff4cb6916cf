-- geolift schema, version 10: the 3D CRS the project's heights are in. The project CRS is the
-- horizontal one (EPSG:28992, RD New); heights taken from a point cloud in a compound CRS whose
-- horizontal part is the project CRS (EPSG:7415, RD New + NAP height) are kept as they are, so the
-- model's heights are in that compound CRS. The first such cloud records it here; CityJSON's
-- referenceSystem names it (as 3dfier does) instead of the 2D project CRS. NULL: no cloud said.
ALTER TABLE project ADD COLUMN crs_3d text;

// Coordinate reference systems: parsing what users type, naming what files carry, choosing the
// project CRS (projected and metric; a geographic source picks the UTM zone of its data).
#pragma once

#include <optional>
#include <string>

#include "ingest/gdal_util.h"

namespace geolift::ingest {

// "EPSG:28992", "epsg:28992" or "28992" -> 28992. Throws UsageError on anything else.
int ParseEpsgCode(const std::string& text);

// A spatial reference for an EPSG code with traditional GIS axis order (easting/longitude first).
SrsPtr SrsFromEpsg(int epsg);
// From user text: "EPSG:N", or any definition GDAL's SetFromUserInput accepts (WKT, PROJ string).
SrsPtr SrsFromUserText(const std::string& text);
SrsPtr CloneSrs(const OGRSpatialReference& srs);

// The EPSG code of the horizontal part of `srs` (the projected or geographic component of a
// compound CRS), when GDAL can identify it.
std::optional<int> HorizontalEpsg(const OGRSpatialReference& srs);

// EPSG code of the WGS 84 / UTM zone containing (lon, lat): 326zz north, 327zz south.
int UtmEpsgFor(double longitude_deg, double latitude_deg);

// The project CRS to adopt for data in `srs` whose extent centre is (x, y) in that CRS: the
// horizontal EPSG when it is projected and metric, the UTM zone when geographic. Throws Error with
// `what` (file and layer) when neither works.
int ChooseProjectEpsg(const OGRSpatialReference& srs, double centre_x, double centre_y,
                      const std::string& what);

// Checks that `epsg` can be a project CRS (projected, metres); throws UsageError otherwise.
void CheckProjectEpsg(int epsg);

// "EPSG:N" when identifiable, else the WKT.
std::string DescribeSrs(const OGRSpatialReference& srs);

// A transformation source -> target, or null when they are the same CRS.
TransformPtr MakeTransform(const OGRSpatialReference& source, const OGRSpatialReference& target,
                           const std::string& what);

}  // namespace geolift::ingest

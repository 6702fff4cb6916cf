// What the project holds, for `geolift info`: a stable JSON document that scripts can rely on.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "sql/connection.h"

namespace geolift::query {

// {"crs": "EPSG:N" | null, "origin": [x, y, z] | null, "schema_version": n, "features": n,
//  "labels": {"unknown": n, "building": n, ...},
//  "layers": [{"id", "name", "source", "driver", "crs", "features", "skipped", "repaired",
//              "unmapped", "ingested_at"}],
//  "reconstructions": [{"id", "name", "format", "source", "crs", "cameras", "images", "points",
//                       "observations", "reference_lla": [lat, lon, alt] | null, "bounds"}],
//  "alignments": [{"reconstruction", "method", "scale", "rms_m", "created_at", "history"}],
//  "posed_images": {"total": n, "by_source": {"sfm:NAME": n, "manual": n}}}
nlohmann::json ProjectInfo(sql::Connection& conn);

// The same as text for people.
std::string FormatProjectInfo(const nlohmann::json& info);

}  // namespace geolift::query

// OGC API - Features of geolift serve: Part 1 (core, GeoJSON) and Part 2 (CRS by reference), as
// GDAL's OAPIF driver, QGIS and other clients read it.
//   GET /                                     landing page
//   GET /conformance                          the conformance classes
//   GET /collections                          `features` (all), `layer-<name>`, `label-<name>`
//   GET /collections/{id}                     one, with its extent and CRSs
//   GET /collections/{id}/items               GeoJSON: ?bbox=&bbox-crs=&crs=&limit=&offset=
//   GET /collections/{id}/items/{featureId}   one feature (features.id)
// The collection list is cached and checked against the database's ingest state at most once a
// second; the items come from the database on every request, through the footprints' GiST index.
#pragma once

#include <memory>

#include "serve/server.h"

namespace geolift::serve {

// Registers the routes on `http`; the returned object (their state) must outlive its serving.
std::shared_ptr<void> AddOgcRoutes(httplib::Server& http, ServeContext& context);

}  // namespace geolift::serve

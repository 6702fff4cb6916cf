// Reports and steps that more than one command shares (lift and build, export and build).
#pragma once

#include <nlohmann/json.hpp>
#include <ostream>
#include <string>

#include "lift/lift_db.h"

namespace geolift::cli {

// The lift request for a rule file (empty: the built-in default rules), with the file's text.
lift::LiftRequest LiftRequestFor(const std::string& rules_path);

// `geolift lift`'s report of a run: as text (features per rule, height sources, validity counts,
// timings) and as its --json object.
void PrintLiftRun(const lift::LiftRun& run, std::ostream& out);
nlohmann::json LiftRunJson(const lift::LiftRun& run);

// Writes the model as FORMAT (cityjson | obj | ply | gltf) to OUT, written whole and then renamed
// into place; prints a line on what was written to `report` and returns the same as JSON (path,
// format, features, triangles, bytes, files). `shown_as` is the path the report names (build
// writes into a work folder and moves the files to shown_as after its commit); empty: OUT.
nlohmann::json WriteModel(const lift::LiftedModel& model, const std::string& format,
                          const std::string& out, std::ostream& report,
                          const std::string& shown_as = "");

}  // namespace geolift::cli

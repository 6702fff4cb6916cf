// geolift export colmap DIR --reconstruction NAME: an aligned reconstruction as a COLMAP model.
#pragma once

#include <string>

#include "cli/context.h"

namespace geolift::cli {

struct ExportColmapOptions {
  std::string dir;
  std::string reconstruction;
  std::string frame = "local";  // local | crs
};

int RunExportColmap(const Context& ctx, const ExportColmapOptions& options);

// The footer text of `geolift export --help` about the COLMAP export.
extern const char* const kExportColmapHelp;

}  // namespace geolift::cli

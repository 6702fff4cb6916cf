// The flags `geolift render`, `geolift context` and the context jobs (`geolift jobs submit
// context`, `geolift slurm submit context`) share: what to write (query::ContextSettings), threads
// and the JSON summary.
#pragma once

#include <tbb/global_control.h>

#include <CLI/CLI.hpp>
#include <memory>
#include <string>

#include "query/context_settings.h"

namespace geolift::cli {

struct CommonRenderOptions {
  std::string out;
  query::ContextSettings settings;
  int jobs = 0;
  bool json = false;
  std::string detections;  // DETS.json for the seg_features output
  std::string seg_dtype = "float16";

  // The settings' write options, with the seg_features writer (segment library) when asked for.
  query::ContextWriteOptions WriteOptions() const;
  // Null for --jobs 0 (every core); a UsageError for a negative count.
  std::unique_ptr<tbb::global_control> Threads() const;
};

// --format, --outputs, --contact-sheet, --compress, --range, --ray-api (the settings) and --jobs,
// --json, --detections, --seg-dtype.
void AddCommonOptions(CLI::App* c, CommonRenderOptions& o);
// The settings' flags alone.
void AddContextSettingsOptions(CLI::App* c, query::ContextSettings& s);

}  // namespace geolift::cli

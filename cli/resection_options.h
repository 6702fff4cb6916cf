// The flags `geolift resection` and the resection jobs (`geolift jobs submit resection`, `geolift
// slurm submit resection`) share: everything that decides a photo's result.
#pragma once

#include <CLI/CLI.hpp>

#include "resect/resection_run.h"

namespace geolift::cli {

struct ResectionFlags {
  resect::ResectionRunOptions run;
  bool no_gis = false;
  bool no_gps = false;
  bool no_render_check = false;
  bool no_guided = false;
  bool no_twin_shifts = false;

  // The run's options with the --no-* flags applied; a UsageError naming a wrong option.
  resect::ResectionRunOptions Resolved() const;
};

// --reconstruction (required), --camera, --same-camera, --clusters, the pose, map and matching
// options, --no-gis, --no-gps, --no-render-check, --no-guided.
void AddResectionFlags(CLI::App* c, ResectionFlags& f);

}  // namespace geolift::cli

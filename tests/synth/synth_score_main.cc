// geolift-synth-score: scores a geolift project built from a synthetic campus against the
// generator's exact truth (bench/run_truth_campus.sh).
#include <fmt/format.h>

#include <cstdio>
#include <iostream>
#include <optional>
#include <string>
#include <string_view>

#include "core/error.h"
#include "sql/connection.h"
#include "tests/synth/synth_score.h"
#include "tests/synth/synthetic_campus.h"

namespace {

constexpr std::string_view kUsage =
    "usage: geolift-synth-score --scene default|acceptance-small|acceptance-full --db URL\n"
    "                           [--recon NAME] [--layer NAME] [--context DIR]\n"
    "                           [--alignment-only] [--json]\n"
    "\n"
    "Regenerates the synthetic campus the scene names (what `geolift-synth` writes with no flags,\n"
    "--acceptance small or --acceptance full) and scores the project in database URL against its\n"
    "exact truth: the current alignment of reconstruction NAME (default campus) at the site's\n"
    "edges; every mesh of map layer NAME (default synthetic_campus) against the true ground and\n"
    "roof heights; and, with --context, the depth.npy and labels.npy that `geolift context --all\n"
    "--out DIR` wrote for each camera against exact ray casts of the true scene. Prints a table\n"
    "with the targets of issue 12 (or JSON).\n";

int Run(int argc, char** argv) {
  std::optional<std::string> scene_name, db;
  std::string recon = "campus", layer = "synthetic_campus";
  std::optional<std::string> context;
  bool alignment_only = false, json = false;
  for (int i = 1; i < argc; ++i) {
    const std::string_view arg = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) geolift::FailUsage("{} needs a value", arg);
      return argv[++i];
    };
    if (arg == "--help" || arg == "-h") {
      std::fputs(kUsage.data(), stdout);
      return 0;
    } else if (arg == "--scene") {
      scene_name = value();
    } else if (arg == "--db") {
      db = value();
    } else if (arg == "--recon") {
      recon = value();
    } else if (arg == "--layer") {
      layer = value();
    } else if (arg == "--context") {
      context = value();
    } else if (arg == "--alignment-only") {
      alignment_only = true;
    } else if (arg == "--json") {
      json = true;
    } else {
      geolift::FailUsage("unknown argument '{}'\n\n{}", arg, kUsage);
    }
  }
  if (!scene_name || !db) geolift::FailUsage("--scene and --db are required\n\n{}", kUsage);
  geolift::synth::SynthOptions options;
  if (*scene_name == "acceptance-small") {
    options = geolift::synth::AcceptanceOptions(true);
  } else if (*scene_name == "acceptance-full") {
    options = geolift::synth::AcceptanceOptions(false);
  } else if (*scene_name != "default") {
    geolift::FailUsage("--scene wants default, acceptance-small or acceptance-full");
  }
  const geolift::synth::SynthScene scene = geolift::synth::GenerateSyntheticCampus(options);
  geolift::sql::Connection conn = geolift::sql::Connection::Open(*db);
  geolift::synth::PipelineScore score;
  const auto alignment = geolift::synth::CurrentAlignment(conn, recon);
  if (!alignment) geolift::Fail("reconstruction {} has no current alignment", recon);
  const auto aligned = geolift::synth::ScoreAlignment(scene, *alignment);
  if (alignment_only) {
    if (json) {
      std::cout << nlohmann::json{{"edge_max_m", aligned.edge_max_m},
                                  {"edge_mean_m", aligned.edge_mean_m},
                                  {"rotation_deg", aligned.rotation_deg}}
                       .dump()
                << "\n";
    } else {
      fmt::print("site-edge error max {:.3f} m, mean {:.3f} m; rotation error {:.4f} deg\n",
                 aligned.edge_max_m, aligned.edge_mean_m, aligned.rotation_deg);
    }
    return 0;
  }
  // The ICP targets are the acceptance scene's; the demo's alignment is reported only.
  if (*scene_name == "default") {
    score.after_gcp = aligned;
  } else {
    score.after_icp = aligned;
  }
  score.meshes = geolift::synth::ScoreMeshes(conn, scene, layer);
  if (context) score.images = geolift::synth::ScoreImages(scene, *context);
  if (json) {
    std::cout << geolift::synth::ScoreJson(score).dump(1) << "\n";
  } else {
    geolift::synth::Targets targets;
    if (*scene_name == "default") targets.ground_m = 0.1;  // the demo campus's own target
    std::cout << geolift::synth::FormatScore(score, targets);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return Run(argc, argv);
  } catch (const geolift::UsageError& error) {
    fmt::print(stderr, "geolift-synth-score: {}\n", error.what());
    return 2;
  } catch (const std::exception& error) {
    fmt::print(stderr, "geolift-synth-score: {}\n", error.what());
    return 1;
  }
}

// geolift align NAME (--gcp FILE.csv | --from-georef): place a reconstruction in the map frame.
#include <fmt/format.h>

#include <iostream>

#include "cli/context.h"
#include "core/error.h"
#include "ingest/align_db.h"
#include "ingest/classify_db.h"
#include "lift/icp.h"
#include "lift/lift_db.h"

namespace geolift::cli {
namespace {

struct AlignCommandOptions {
  std::string name;
  std::string gcp, gps, images;
  bool from_georef = false;
  bool icp = false;
  lift::IcpOptions icp_options;
  bool json = false;
  ingest::AlignOptions align;
  bool outlier_factor_given = false;  // deprecated --outlier-factor: accepted, ignored
};

nlohmann::json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }
nlohmann::json Optional(const std::optional<double>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json();
}

nlohmann::json ReportJson(const ingest::AlignReport& r) {
  const Sim3d& s = r.alignment.map_from_sfm;
  nlohmann::json rotation = nlohmann::json::array();
  for (int i = 0; i < 3; ++i)
    rotation.push_back({s.rotation(i, 0), s.rotation(i, 1), s.rotation(i, 2)});
  nlohmann::json gcps = nlohmann::json::array();
  for (const auto& g : r.alignment.gcps) {
    gcps.push_back({{"line", g.line},
                    {"sfm", Vec(g.sfm)},
                    {"map", Vec(g.map)},
                    {"residual_m", Vec(g.residual_m)},
                    {"error_m", g.residual_m.norm()},
                    {"used", g.used},
                    {"leverage", g.leverage},
                    {"normalised_residual", Optional(g.normalised_residual)},
                    {"p_value", Optional(g.p_value)}});
  }
  nlohmann::json cameras = nlohmann::json::array();
  for (const auto& c : r.cameras) {
    cameras.push_back({{"image", c.image},
                       {"gps_map", Vec(c.gps_map)},
                       {"centre_map", Vec(c.centre_map)},
                       {"error_m", c.error_m},
                       {"used", c.used}});
  }
  return {{"scale", s.scale},
          {"rotation", rotation},
          {"translation", Vec(s.translation)},
          {"rms_m", r.alignment.rms_m},
          {"gcps", gcps},
          {"method", r.alignment.method},
          {"dropped_line",
           r.alignment.dropped_line ? nlohmann::json(*r.alignment.dropped_line) : nlohmann::json()},
          {"cameras", cameras},
          {"alignment_id", r.alignment_id},
          {"posed_images", r.posed_images},
          {"points_positioned", r.points_positioned},
          {"warnings", r.alignment.warnings},
          {"details", r.alignment.details}};
}

void PrintReport(const std::string& name, const ingest::AlignReport& r) {
  const Sim3d& s = r.alignment.map_from_sfm;
  std::cout << fmt::format("aligned {} ({}): RMS {:.4f} m", name, r.alignment.method,
                           r.alignment.rms_m);
  if (!r.alignment.gcps.empty())
    std::cout << fmt::format(" over {} GCPs",
                             r.alignment.gcps.size() - (r.alignment.dropped_line ? 1 : 0));
  std::cout << "\n";
  for (const auto& w : r.alignment.warnings) std::cout << "  warning: " << w << "\n";
  const nlohmann::json& test = r.alignment.details.contains("gcp_test")
                                   ? r.alignment.details["gcp_test"]
                                   : nlohmann::json::object();
  if (!test.empty()) {
    // After a drop, sigma as the kept GCPs give it (the first estimate includes the blunder).
    const bool after_drop = test.contains("after_drop");
    const nlohmann::json& final_test = after_drop ? test["after_drop"] : test;
    std::cout << fmt::format(
        "  GCP test: residuals over their predicted spread (leverage-corrected, externally "
        "studentised), sigma {:.3f} m ({}{}); {}\n",
        final_test.value("sigma_m", 0.0), final_test.value("sigma_source", ""),
        after_drop && final_test.value("sigma_source", "") == "estimated" ? " from the GCPs kept"
                                                                          : "",
        test.value("searched", false)
            ? fmt::format("a GCP is dropped above {:.2f} ({}, alpha {} over {} GCPs)",
                          test.value("critical_normalised_residual", 0.0),
                          test.value("distribution", ""), test.value("alpha", 0.0),
                          test.value("gcps_tested", 0))
            : test.value("note", std::string("none dropped")));
  }
  if (r.alignment.dropped_line) {
    for (const auto& g : r.alignment.gcps) {
      if (g.line == *r.alignment.dropped_line) {
        std::cout << fmt::format(
            "  dropped the GCP on line {} as a gross outlier: {:.3f} m off, normalised residual "
            "{:.1f}\n",
            g.line, g.residual_m.norm(), g.normalised_residual.value_or(0.0));
      }
    }
  }
  std::cout << fmt::format("  x_map = {:.9g} * R * x_sfm + [{:.4f}, {:.4f}, {:.4f}]\n", s.scale,
                           s.translation.x(), s.translation.y(), s.translation.z());
  for (int i = 0; i < 3; ++i) {
    std::cout << fmt::format("  R[{}] = [{:+.9f}, {:+.9f}, {:+.9f}]\n", i, s.rotation(i, 0),
                             s.rotation(i, 1), s.rotation(i, 2));
  }
  if (!r.alignment.gcps.empty()) {
    std::cout << "  GCP residuals (m):  line      dx        dy        dz     error  normalised  "
                 "leverage\n";
    for (const auto& g : r.alignment.gcps) {
      std::cout << fmt::format(
          "                    {:>4} {:>9.4f} {:>9.4f} {:>9.4f} {:>9.4f} {:>11} {:>9.3f}{}\n",
          g.line, g.residual_m.x(), g.residual_m.y(), g.residual_m.z(), g.residual_m.norm(),
          g.normalised_residual ? fmt::format("{:.2f}", *g.normalised_residual) : "-", g.leverage,
          g.used ? "" : "  (dropped)");
    }
  }
  if (!r.cameras.empty()) {
    std::cout << "  camera GPS residuals (m):\n";
    for (const auto& c : r.cameras) {
      std::cout << fmt::format("    {:<28} {:>8.3f}{}\n", c.image, c.error_m,
                               c.used ? "" : "  (outlier)");
    }
  }
  std::cout << fmt::format(
      "  posed {} image(s) as sfm:{}, positioned {} point(s) in the map frame\n", r.posed_images,
      name, r.points_positioned);
}

// --icp: refine the current alignment against the lifted model.
int RunIcp(const Context& ctx, const AlignCommandOptions& o) {
  if (!o.gcp.empty() || o.from_georef)
    FailUsage(
        "--icp refines the current alignment; give it alone (without --gcp or --from-georef)");
  sql::Connection conn = ctx.Connect();
  sql::Transaction tx(conn);
  const ingest::CurrentAlignment current = ingest::LoadCurrentAlignment(conn, o.name);
  const lift::LiftedModel model = lift::LoadModel(conn);
  const lift::IcpResult icp =
      lift::RefineByIcp(model, current.points_sfm, current.map_from_sfm, o.icp_options);
  ingest::Alignment refined;
  refined.method = "icp";
  refined.map_from_sfm = icp.map_from_sfm;
  refined.rms_m = icp.rms_after_m;
  refined.details = {{"refined_from", current.method},
                     {"iterations", icp.iterations},
                     {"converged", icp.converged},
                     {"points", icp.points},
                     {"used", icp.used},
                     {"used_share", icp.points ? static_cast<double>(icp.used) / icp.points : 0.0},
                     {"median_distance_before_m", icp.median_before_m},
                     {"median_distance_after_m", icp.median_after_m},
                     {"rms_before_m", icp.rms_before_m},
                     {"rms_after_m", icp.rms_after_m}};
  if (!icp.converged)
    refined.warnings.push_back(
        fmt::format("ICP stopped after {} iterations without converging", icp.iterations));
  const ingest::AlignReport report = ingest::StoreAlignment(conn, o.name, refined);
  tx.Commit();
  if (o.json) {
    PrintJson(ReportJson(report));
    return 0;
  }
  const Sim3d& s = icp.map_from_sfm;
  const Sim3d delta = s * current.map_from_sfm.Inverse();
  const double angle_deg = Eigen::AngleAxisd(delta.rotation).angle() * 180 / M_PI;
  std::cout << fmt::format("refined {} by ICP against the lifted model ({} iterations{}):\n",
                           o.name, icp.iterations, icp.converged ? "" : ", not converged");
  std::cout << fmt::format("  points: {} of {} near the model ({:.0f}%)\n", icp.used, icp.points,
                           icp.points ? 100.0 * icp.used / icp.points : 0.0);
  std::cout << fmt::format("  median distance to the model: {:.3f} m before, {:.3f} m after\n",
                           icp.median_before_m, icp.median_after_m);
  std::cout << fmt::format("  RMS of the points within {:.1f} m: {:.3f} m before, {:.3f} m after\n",
                           4 * o.icp_options.min_distance_m, icp.rms_before_m, icp.rms_after_m);
  std::cout << fmt::format("  the alignment moved by {:.3f} deg and scale x{:.6f}\n", angle_deg,
                           delta.scale);
  std::cout << fmt::format("  x_map = {:.9g} * R * x_sfm + [{:.4f}, {:.4f}, {:.4f}]\n", s.scale,
                           s.translation.x(), s.translation.y(), s.translation.z());
  std::cout << fmt::format(
      "  posed {} image(s), positioned {} point(s); re-run geolift lift to use the refined "
      "points\n",
      report.posed_images, report.points_positioned);
  return 0;
}

int RunAlign(const Context& ctx, const AlignCommandOptions& o) {
  if (o.icp) return RunIcp(ctx, o);
  ingest::AlignRequest request;
  request.name = o.name;
  if (!o.gcp.empty()) request.gcp = o.gcp;
  request.from_georef = o.from_georef;
  if (!o.gps.empty()) request.gps = o.gps;
  if (!o.images.empty()) request.images_dir = o.images;
  request.options = o.align;
  if (o.outlier_factor_given) {
    std::cerr << "warning: --outlier-factor is deprecated and ignored: GCP outliers are now found "
                 "by their residual over its predicted spread (see --gcp-sigma, --gcp-alpha)\n";
  }
  request.Check();
  sql::Connection conn = ctx.Connect();
  sql::Transaction tx(conn);
  const ingest::AlignReport report = ingest::AlignReconstruction(conn, request);
  // The points are in the map frame now: classify them against it (geolift classify).
  ingest::ClassifyOptions classify;
  classify.refresh = true;
  const ingest::ClassifyReport classes = ingest::ClassifyReconstruction(conn, o.name, classify);
  tx.Commit();
  if (o.json) {
    nlohmann::json doc = ReportJson(report);
    doc["classification"] = ingest::ClassifyReportJson(classes);
    PrintJson(doc);
  } else {
    PrintReport(o.name, report);
    std::cout << fmt::format("  classified its points: {} ground, {} building (geolift classify)\n",
                             classes.classes.count(2) ? classes.classes.at(2) : 0,
                             classes.classes.count(6) ? classes.classes.at(6) : 0);
  }
  return 0;
}

}  // namespace

void RegisterAlignCommand(CLI::App& app, Context& ctx) {
  auto o = std::make_shared<AlignCommandOptions>();
  CLI::App* a = app.add_subcommand(
      "align", "Place a reconstruction in the map frame (GCPs or its geographic reference)");
  a->add_option("NAME", o->name, "The reconstruction (as named at ingest)")->required();
  a->add_option(
       "--gcp", o->gcp,
       "CSV with header sfm_x,sfm_y,sfm_z,map_x,map_y,map_z (map_z may be empty on every row)")
      ->check(CLI::ExistingFile);
  a->add_flag(
      "--from-georef", o->from_georef,
      "Use the reconstruction's own reference: OpenSfM reference_lla, or GPS-tagged cameras");
  a->add_option("--gps", o->gps, "With --from-georef: a name,lat,lon,alt CSV of camera positions")
      ->check(CLI::ExistingFile);
  a->add_option("--images", o->images,
                "With --from-georef: folder of the images, for their EXIF GPS")
      ->check(CLI::ExistingDirectory);
  a->add_option_function<double>(
       "--gcp-sigma", [o](double sigma_m) { o->align.gcp_sigma_m = sigma_m; },
       "Click accuracy of the GCPs: metres, 1 sigma per map coordinate (e.g. 0.02-0.05 for "
       "surveyed marks, 0.3-1 for corners picked on a map or orthophoto). Default: estimated from "
       "the GCPs' residuals, leaving out the GCP judged (possible from 4 GCPs); with 3 nothing "
       "can be tested and 0.5 m, a corner picked on a large-scale map, is assumed for the report. "
       "Give it when you know it: with few GCPs the estimate is rough and the test then needs a "
       "blunder of many sigmas")
      ->check(CLI::PositiveNumber);
  a->add_option("--gcp-alpha", o->align.outlier_alpha,
                "Significance of the GCP outlier test: the chance that a set of good GCPs loses "
                "one (Bonferroni over the GCPs)")
      ->capture_default_str();
  a->add_option_function<double>(
      "--outlier-factor", [o](double) { o->outlier_factor_given = true; },
      "Deprecated and ignored (the old leave-one-out factor); see --gcp-sigma and --gcp-alpha");
  a->add_option("--ground-height", o->align.ground_height_m,
                "Map ground height for GCPs without map_z (metres)")
      ->capture_default_str();
  a->add_flag("--icp", o->icp,
              "Refine the current alignment by robust point-to-plane ICP against the lifted model");
  a->add_option("--icp-max-distance", o->icp_options.initial_distance_m,
                "ICP: ignore points farther than this from the model at first (m)")
      ->capture_default_str();
  a->add_flag("--json", o->json, "Print {scale, rotation, translation, rms_m, gcps, ...} as JSON");
  a->footer(
      "\nWith heights in the GCP file: a 3D similarity (least squares). Without (corners clicked "
      "on a\n"
      "2D map): the SfM up direction from the cameras, checked against the ground plane of the\n"
      "points, then a 2D similarity and the vertical offset that puts the ground at "
      "--ground-height.\n"
      "With 5 or more GCPs one gross outlier may be dropped: each GCP's residual is divided by "
      "its\n"
      "predicted spread, sigma * sqrt(1 - leverage) (a far GCP pulls the fit to itself, so its\n"
      "residual is small by nature), with sigma from --gcp-sigma or estimated without that GCP;\n"
      "the worst is dropped when its normalised residual exceeds the chi-square (sigma given) or\n"
      "F (estimated) quantile at --gcp-alpha / n. Every GCP's normalised residual is reported\n"
      "(about 1 for a GCP as good as sigma). The result is the current\n"
      "alignment (earlier ones stay in the alignments table); the reconstruction's images become\n"
      "posed images (geolift images) and its points get their map-frame geometry.\n"
      "--icp then refines it against the lifted model (geolift lift first): points near the "
      "model's\n"
      "surfaces count, with Huber weights and a shrinking distance limit; re-lift afterwards.\n\n"
      "  x_map = scale * rotation * x_sfm + translation   (x_map in the project CRS)");
  a->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunAlign(ctx, *o); }; });
}

}  // namespace geolift::cli

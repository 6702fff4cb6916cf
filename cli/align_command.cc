// geolift align NAME (--gcp FILE.csv | --from-georef): place a reconstruction in the map frame.
#include <fmt/format.h>

#include <Eigen/Geometry>
#include <iostream>
#include <map>

#include "cli/context.h"
#include "core/error.h"
#include "ingest/align_db.h"
#include "ingest/classify_db.h"
#include "lift/icp.h"
#include "lift/lift_db.h"
#include "lift/rules.h"

namespace geolift::cli {
namespace {

// --icp: the refine/re-lift loop.
struct IcpLoopOptions {
  int rounds = 10;             // at most this many refine + re-lift rounds
  double tolerance_m = 0.005;  // stop when a round moves the extent's corners less than this

  void Check() const {
    if (rounds < 1) FailUsage("--icp-rounds must be at least 1");
    if (!(tolerance_m > 0)) FailUsage("--icp-tolerance-m must be positive");
  }
};

struct AlignCommandOptions {
  std::string name;
  std::string gcp, gps, images;
  bool from_georef = false;
  bool icp = false;
  lift::IcpOptions icp_options;
  IcpLoopOptions icp_loop;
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

// How far `after` moves the corners of the box of the points (as `before` places them, map frame)
// from where `before` puts them, and the angle between the two rotations.
struct AlignmentChange {
  double corners_m = 0;
  double angle_deg = 0;
};
AlignmentChange ChangeBetween(const std::vector<Eigen::Vector3d>& points_sfm, const Sim3d& before,
                              const Sim3d& after) {
  Eigen::AlignedBox3d box;
  for (const auto& p : points_sfm) box.extend(before * p);
  const Sim3d after_from_before = after * before.Inverse();
  AlignmentChange c;
  if (!box.isEmpty()) {
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d corner = box.corner(static_cast<Eigen::AlignedBox3d::CornerType>(k));
      c.corners_m = std::max(c.corners_m, (after_from_before * corner - corner).norm());
    }
  }
  c.angle_deg =
      Eigen::AngleAxisd(NearestRotation(after.rotation * before.rotation.transpose())).angle() *
      180 / M_PI;
  return c;
}

nlohmann::json CountsJson(const std::map<std::string, int64_t>& counts) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [k, n] : counts) j[k] = n;
  return j;
}

// Alternates ICP against the surfaces not lifted from this reconstruction's points (see
// lift::SelectIcpTargets) and a re-lift with the last lift's rules, in one transaction, until a
// round moves the alignment by less than the tolerance: the stored alignment, the points' map
// positions and the meshes are all from the last round.
int RunIcp(const Context& ctx, const AlignCommandOptions& o) {
  if (!o.gcp.empty() || o.from_georef)
    FailUsage(
        "--icp refines the current alignment; give it alone (without --gcp or --from-georef)");
  o.icp_loop.Check();
  o.icp_options.Check();
  sql::Connection conn = ctx.Connect();
  sql::Transaction tx(conn);
  ingest::CurrentAlignment current = ingest::LoadCurrentAlignment(conn, o.name);
  const std::string refined_from = current.method;
  lift::LiftedModel model = lift::LoadModel(conn);
  if (model.meshes.empty()) Fail("the lifted model is empty: run geolift lift first");
  const std::optional<lift::StoredLiftRun> last_lift = lift::LastLiftRun(conn);
  if (!last_lift) Fail("no lift is recorded (lift_runs): run geolift lift first");
  lift::LiftRequest relift;
  relift.rules = lift::ParseRules(last_lift->rules_yaml, last_lift->rules_source);
  relift.rules_yaml = last_lift->rules_yaml;
  std::optional<std::vector<std::string>> point_sources = last_lift->point_sources;

  nlohmann::json rounds = nlohmann::json::array();
  ingest::AlignReport report;
  lift::IcpResult first, icp;
  lift::IcpTargets targets;
  int total_iterations = 0;
  bool loop_converged = false;
  std::vector<std::string> warnings;
  lift::LiftRun lift_run;
  for (int round = 1; round <= o.icp_loop.rounds; ++round) {
    targets = lift::SelectIcpTargets(model, o.name, point_sources);
    icp = lift::RefineByIcp(model, targets.weights, current.points_sfm, current.map_from_sfm,
                            o.icp_options);
    if (round == 1) first = icp;
    total_iterations += icp.iterations;
    const AlignmentChange change =
        ChangeBetween(current.points_sfm, current.map_from_sfm, icp.map_from_sfm);
    loop_converged = change.corners_m < o.icp_loop.tolerance_m;
    if (!icp.converged)
      warnings.push_back(fmt::format("round {}: ICP stopped after {} iterations without converging",
                                     round, icp.iterations));
    nlohmann::json r = {{"round", round},
                        {"iterations", icp.iterations},
                        {"converged", icp.converged},
                        {"used", icp.used},
                        {"used_per_kind", CountsJson(icp.used_per_kind)},
                        {"vertical_constrained", icp.vertical_constrained},
                        {"median_distance_before_m", icp.median_before_m},
                        {"median_distance_after_m", icp.median_after_m},
                        {"rms_before_m", icp.rms_before_m},
                        {"rms_after_m", icp.rms_after_m},
                        {"change_m", change.corners_m},
                        {"change_deg", change.angle_deg},
                        {"target_triangles", CountsJson(targets.used)},
                        {"left_out_triangles", CountsJson(targets.left_out)}};
    rounds.push_back(r);
    const bool last = loop_converged || round == o.icp_loop.rounds;
    if (last && !loop_converged)
      warnings.push_back(fmt::format(
          "the alignment still moved by {:.4f} m in round {} (tolerance {} m): raise --icp-rounds",
          change.corners_m, round, o.icp_loop.tolerance_m));
    if (last && !icp.vertical_constrained)
      warnings.push_back(
          "no horizontal surface with heights independent of these points was near them: the "
          "vertical offset (at the ground under the points) is kept from the first alignment");
    ingest::Alignment refined;
    refined.method = "icp";
    refined.map_from_sfm = icp.map_from_sfm;
    refined.rms_m = icp.rms_after_m;
    refined.warnings = warnings;
    refined.details = {
        {"refined_from", refined_from},
        {"iterations", total_iterations},
        {"converged", icp.converged},
        {"points", icp.points},
        {"used", icp.used},
        {"used_share", icp.points ? static_cast<double>(icp.used) / icp.points : 0.0},
        {"median_distance_before_m", first.median_before_m},
        {"median_distance_after_m", icp.median_after_m},
        {"rms_before_m", first.rms_before_m},
        {"rms_after_m", icp.rms_after_m},
        {"rounds", rounds},
        {"loop_converged", loop_converged},
        {"tolerance_m", o.icp_loop.tolerance_m},
        {"max_rounds", o.icp_loop.rounds},
        {"vertical_constrained", icp.vertical_constrained},
        {"lift_point_sources", point_sources ? nlohmann::json(*point_sources) : nlohmann::json()},
        {"target_triangles", CountsJson(targets.used)},
        {"left_out_triangles", CountsJson(targets.left_out)}};
    // Stored and the points positioned for the re-lift (each round's alignment stays in the
    // history; the last one is current).
    report = ingest::StoreAlignment(conn, o.name, refined);
    lift_run = lift::LiftProject(conn, relift);
    current.map_from_sfm = icp.map_from_sfm;
    if (last) break;
    point_sources = lift_run.point_sources;
    model = lift::LoadModel(conn);
  }
  tx.Commit();
  if (o.json) {
    PrintJson(ReportJson(report));
    return 0;
  }
  std::cout << fmt::format(
      "refined {} by ICP against the surfaces not lifted from its points, re-lifting after each "
      "of {} round(s){}:\n",
      o.name, rounds.size(), loop_converged ? "" : " (not converged)");
  std::cout
      << "  round  iterations  used points  median before/after (m)  moved (m)  moved (deg)\n";
  for (const auto& r : rounds) {
    std::cout << fmt::format(
        "  {:>5}  {:>6}{:<4}  {:>11}  {:>10.4f} / {:<10.4f}  {:>9.4f}  {:>11.5f}\n",
        r["round"].get<int>(), r["iterations"].get<int>(), r["converged"].get<bool>() ? "" : " (*)",
        r["used"].get<int64_t>(), r["median_distance_before_m"].get<double>(),
        r["median_distance_after_m"].get<double>(), r["change_m"].get<double>(),
        r["change_deg"].get<double>());
  }
  std::cout << "  (*: not converged)  targets (triangles):";
  for (const auto& [kind, n] : targets.used) std::cout << fmt::format(" {} {}", kind, n);
  std::cout << "; left out:";
  for (const auto& [kind, n] : targets.left_out) std::cout << fmt::format(" {} {}", kind, n);
  std::cout << "\n";
  for (const auto& w : warnings) std::cout << "  warning: " << w << "\n";
  const Sim3d& s = icp.map_from_sfm;
  std::cout << fmt::format("  x_map = {:.9g} * R * x_sfm + [{:.4f}, {:.4f}, {:.4f}]\n", s.scale,
                           s.translation.x(), s.translation.y(), s.translation.z());
  std::cout << fmt::format(
      "  posed {} image(s), positioned {} point(s) and re-lifted {} meshes with them\n",
      report.posed_images, report.points_positioned, lift_run.stored);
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
  a->add_option("--icp-rounds", o->icp_loop.rounds,
                "ICP: at most this many rounds of refine and re-lift")
      ->capture_default_str();
  a->add_option("--icp-tolerance-m", o->icp_loop.tolerance_m,
                "ICP: stop when a round moves the corners of the points' extent less than this (m)")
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
      "--icp then refines it against the lifted model (geolift lift first) and re-lifts, round\n"
      "after round, until a round moves the corners of the points' extent by less than\n"
      "--icp-tolerance-m. Its targets are the surfaces whose geometry does not come from this\n"
      "reconstruction's points: building walls (from the footprints), and roofs and ground whose\n"
      "heights come from attributes, levels, overrides, the rules' defaults (ground) or other\n"
      "clouds. Each point belongs to its nearest surface; only points on targets count (Huber\n"
      "weights, a shrinking distance limit). Walls fix the rotation (tilt too), scale and\n"
      "horizontal position; only independent horizontal surfaces fix the vertical offset, which\n"
      "is kept at the ground under the points otherwise.\n\n"
      "  x_map = scale * rotation * x_sfm + translation   (x_map in the project CRS)");
  a->callback([&ctx, o] { ctx.action = [&ctx, o] { return RunAlign(ctx, *o); }; });
}

}  // namespace geolift::cli

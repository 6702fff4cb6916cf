#include "query/info.h"

#include <fmt/format.h>

#include "sql/migrate.h"
#include "sql/project.h"

namespace geolift::query {

nlohmann::json ProjectInfo(sql::Connection& conn) {
  nlohmann::json info;
  const auto project = sql::LoadProject(conn);
  info["crs"] = project ? nlohmann::json(project->crs) : nlohmann::json();
  info["origin"] =
      (project && project->origin)
          ? nlohmann::json({project->origin->x(), project->origin->y(), project->origin->z()})
          : nlohmann::json();
  info["schema_version"] = sql::CurrentSchemaVersion(conn);

  sql::Result total = conn.Exec("SELECT count(*) FROM features");
  info["features"] = total.Int(0, 0);
  nlohmann::json labels = nlohmann::json::object();
  sql::Result per_label = conn.Exec(
      "SELECT l.name, count(f.id) FROM labels l LEFT JOIN features f ON f.label_id = l.id "
      "GROUP BY l.id, l.name ORDER BY l.id");
  for (int i = 0; i < per_label.Rows(); ++i)
    labels[std::string(per_label.Text(i, 0))] = per_label.Int(i, 1);
  info["labels"] = labels;

  nlohmann::json layers = nlohmann::json::array();
  sql::Result lr = conn.Exec(
      "SELECT id, name, source_path, source_driver, source_crs, feature_count, skipped_count, "
      "repaired_count, unmapped_count, to_char(ingested_at AT TIME ZONE 'UTC', "
      "'YYYY-MM-DD\"T\"HH24:MI:SS\"Z\"') FROM layers ORDER BY id");
  for (int i = 0; i < lr.Rows(); ++i) {
    layers.push_back({{"id", lr.Int(i, 0)},
                      {"name", lr.Text(i, 1)},
                      {"source", lr.Text(i, 2)},
                      {"driver", lr.Text(i, 3)},
                      {"crs", lr.Text(i, 4)},
                      {"features", lr.Int(i, 5)},
                      {"skipped", lr.Int(i, 6)},
                      {"repaired", lr.Int(i, 7)},
                      {"unmapped", lr.Int(i, 8)},
                      {"ingested_at", lr.Text(i, 9)}});
  }
  info["layers"] = layers;

  nlohmann::json recons = nlohmann::json::array();
  sql::Result rr = conn.Exec(
      "SELECT r.id, r.name, r.format, r.source_path, r.crs, r.camera_count, r.image_count, "
      "r.point_count, r.observation_count, r.reference_lat, r.reference_lon, r.reference_alt, "
      "r.min_x, r.min_y, r.min_z, r.max_x, r.max_y, r.max_z, d.source, d.source_path, "
      "d.point_count, d.descriptor_count FROM reconstructions r LEFT JOIN point_descriptor_sets d "
      "ON d.recon_id = r.id ORDER BY r.id");
  for (int i = 0; i < rr.Rows(); ++i) {
    nlohmann::json r = {{"id", rr.Int(i, 0)},
                        {"name", rr.Text(i, 1)},
                        {"format", rr.Text(i, 2)},
                        {"source", rr.Text(i, 3)},
                        {"crs", rr.IsNull(i, 4) ? nlohmann::json() : nlohmann::json(rr.Text(i, 4))},
                        {"cameras", rr.Int(i, 5)},
                        {"images", rr.Int(i, 6)},
                        {"points", rr.Int(i, 7)},
                        {"observations", rr.Int(i, 8)}};
    r["reference_lla"] =
        rr.IsNull(i, 9) ? nlohmann::json()
                        : nlohmann::json({rr.Double(i, 9), rr.Double(i, 10), rr.Double(i, 11)});
    r["bounds"] = rr.IsNull(i, 12)
                      ? nlohmann::json()
                      : nlohmann::json({{rr.Double(i, 12), rr.Double(i, 13), rr.Double(i, 14)},
                                        {rr.Double(i, 15), rr.Double(i, 16), rr.Double(i, 17)}});
    // Point descriptors (migration 0013): null when the points have none.
    r["descriptors"] = rr.IsNull(i, 18) ? nlohmann::json()
                                        : nlohmann::json({{"source", rr.Text(i, 18)},
                                                          {"path", rr.Text(i, 19)},
                                                          {"points", rr.Int(i, 20)},
                                                          {"averaged", rr.Int(i, 21)}});
    recons.push_back(r);
  }
  info["reconstructions"] = recons;

  nlohmann::json alignments = nlohmann::json::array();
  sql::Result ar = conn.Exec(
      "SELECT r.name, a.method, a.scale, a.rms_m, to_char(a.created_at AT TIME ZONE 'UTC', "
      "'YYYY-MM-DD\"T\"HH24:MI:SS\"Z\"'), (SELECT count(*) FROM alignments h WHERE h.recon_id = "
      "a.recon_id) "
      "FROM alignments a JOIN reconstructions r ON r.id = a.recon_id WHERE a.is_current ORDER BY "
      "r.id");
  for (int i = 0; i < ar.Rows(); ++i) {
    alignments.push_back(
        {{"reconstruction", ar.Text(i, 0)},
         {"method", ar.Text(i, 1)},
         {"scale", ar.Double(i, 2)},
         {"rms_m", ar.OptDouble(i, 3) ? nlohmann::json(*ar.OptDouble(i, 3)) : nlohmann::json()},
         {"created_at", ar.Text(i, 4)},
         {"history", ar.Int(i, 5)}});
  }
  info["alignments"] = alignments;
  nlohmann::json posed = nlohmann::json::object();
  sql::Result pr =
      conn.Exec("SELECT source, count(*) FROM posed_images GROUP BY source ORDER BY source");
  int64_t posed_total = 0;
  for (int i = 0; i < pr.Rows(); ++i) {
    posed[std::string(pr.Text(i, 0))] = pr.Int(i, 1);
    posed_total += pr.Int(i, 1);
  }
  info["posed_images"] = {{"total", posed_total}, {"by_source", posed}};
  return info;
}

std::string FormatProjectInfo(const nlohmann::json& info) {
  std::string out;
  if (info["crs"].is_null()) {
    out += "project: no CRS yet (set by geolift init --crs EPSG:N or the first ingested layer)\n";
  } else {
    out += fmt::format("project: {}", info["crs"].get<std::string>());
    if (!info["origin"].is_null()) {
      out += fmt::format(", local origin ({:.1f}, {:.1f}, {:.1f})", info["origin"][0].get<double>(),
                         info["origin"][1].get<double>(), info["origin"][2].get<double>());
    }
    out += "\n";
  }
  out += fmt::format("features: {}\n", info["features"].get<int64_t>());
  for (const auto& [label, n] : info["labels"].items()) {
    if (n.get<int64_t>() > 0) out += fmt::format("  {:<12} {:>8}\n", label, n.get<int64_t>());
  }
  out += fmt::format("layers: {}\n", info["layers"].size());
  for (const auto& l : info["layers"]) {
    std::string extra;
    if (l["skipped"].get<int64_t>() > 0)
      extra += fmt::format(", {} skipped", l["skipped"].get<int64_t>());
    if (l["repaired"].get<int64_t>() > 0)
      extra += fmt::format(", {} repaired", l["repaired"].get<int64_t>());
    if (l["unmapped"].get<int64_t>() > 0)
      extra += fmt::format(", {} unknown label", l["unmapped"].get<int64_t>());
    out += fmt::format("  [{}] {:<28} {:>6} features{}  ({})\n", l["id"].get<int64_t>(),
                       l["name"].get<std::string>(), l["features"].get<int64_t>(), extra,
                       l["source"].get<std::string>());
  }
  out += fmt::format("reconstructions: {}\n", info["reconstructions"].size());
  for (const auto& r : info["reconstructions"]) {
    out += fmt::format(
        "  [{}] {:<20} {:<8} {:>5} cameras {:>6} images {:>10} points {:>10} observations{}\n",
        r["id"].get<int64_t>(), r["name"].get<std::string>(), r["format"].get<std::string>(),
        r["cameras"].get<int64_t>(), r["images"].get<int64_t>(), r["points"].get<int64_t>(),
        r["observations"].get<int64_t>(),
        r["crs"].is_null() ? "  (own frame)" : "  (" + r["crs"].get<std::string>() + ")");
    if (!r["descriptors"].is_null()) {
      const auto& d = r["descriptors"];
      out += fmt::format("      {} points with descriptors ({}: {})\n", d["points"].get<int64_t>(),
                         d["source"].get<std::string>(), d["path"].get<std::string>());
    }
  }
  out += fmt::format("alignments: {}\n", info["alignments"].size());
  for (const auto& a : info["alignments"]) {
    out += fmt::format(
        "  {:<20} {:<15} scale {:.6g}, RMS {} ({} in history)\n",
        a["reconstruction"].get<std::string>(), a["method"].get<std::string>(),
        a["scale"].get<double>(),
        a["rms_m"].is_null() ? std::string("-") : fmt::format("{:.3f} m", a["rms_m"].get<double>()),
        a["history"].get<int64_t>());
  }
  out += fmt::format("posed images: {}", info["posed_images"]["total"].get<int64_t>());
  for (const auto& [source, n] : info["posed_images"]["by_source"].items()) {
    out += fmt::format("  {} {}", source, n.get<int64_t>());
  }
  out += "\n";
  return out;
}

}  // namespace geolift::query

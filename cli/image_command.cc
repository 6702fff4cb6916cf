// geolift images | image add | image export: the posed images (intrinsics + map-frame pose).
#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <iostream>

#include "cli/context.h"
#include "core/camera_file.h"
#include "core/error.h"
#include "ingest/crs.h"
#include "sql/posed_images.h"
#include "sql/project.h"

namespace geolift::cli {
namespace {

// Heading (degrees clockwise from north) and tilt (degrees above the horizon) of the optical axis.
std::pair<double, double> HeadingAndTilt(const Rigid3d& cam_from_map) {
  const Eigen::Vector3d axis = cam_from_map.rotation.conjugate() * Eigen::Vector3d::UnitZ();
  const double heading = std::fmod(std::atan2(axis.x(), axis.y()) * 180 / M_PI + 360.0, 360.0);
  const double tilt = std::asin(std::clamp(axis.z(), -1.0, 1.0)) * 180 / M_PI;
  return {heading, tilt};
}

int RunList(const Context& ctx, bool json) {
  sql::Connection conn = ctx.Connect();
  const auto images = sql::ListPosedImages(conn);
  if (json) {
    nlohmann::json out = nlohmann::json::array();
    for (const auto& im : images) {
      const auto [heading, tilt] = HeadingAndTilt(im.camera.cam_from_map);
      nlohmann::json j = CameraToJson(im.camera);
      j["source"] = im.source;
      j["qualified_name"] = im.QualifiedName();
      j["center"] = {im.center_map.x(), im.center_map.y(), im.center_map.z()};
      j["heading_deg"] = heading;
      j["tilt_deg"] = tilt;
      out.push_back(j);
    }
    PrintJson(out);
    return 0;
  }
  std::cout << fmt::format("{} posed image(s)\n", images.size());
  for (const auto& im : images) {
    const auto [heading, tilt] = HeadingAndTilt(im.camera.cam_from_map);
    std::cout << fmt::format(
        "  {:<32} {:<20} {:>14} {:>5}x{:<5} at ({:.2f}, {:.2f}, {:.2f}) heading {:5.1f} tilt "
        "{:+5.1f}\n",
        im.camera.name, im.source, CameraModelName(im.camera.camera.model), im.camera.camera.width,
        im.camera.camera.height, im.center_map.x(), im.center_map.y(), im.center_map.z(), heading,
        tilt);
  }
  return 0;
}

int RunAdd(const Context& ctx, const std::string& file, bool replace) {
  const PosedCamera camera = ReadCameraFile(file);
  sql::Connection conn = ctx.Connect();
  sql::Transaction tx(conn);
  const auto project = sql::LoadProject(conn);
  if (!project)
    Fail("the project has no CRS yet; ingest a map or run geolift init --crs EPSG:N first");
  if (ingest::ParseEpsgCode(camera.crs) != project->srid) {
    Fail("{}: the camera is in {}, the project in {}; give its pose in the project CRS", file,
         camera.crs, project->crs);
  }
  const int64_t id = sql::InsertPosedImage(conn, camera, "manual", {}, replace);
  tx.Commit();
  std::cout << fmt::format("added posed image manual/{} (id {})\n", camera.name, id);
  return 0;
}

int RunExport(const Context& ctx, const std::string& name, const std::string& out) {
  sql::Connection conn = ctx.Connect();
  const sql::PosedImageRecord record = sql::FindPosedImage(conn, name);
  const std::string text = CameraToJson(record.camera).dump(2) + "\n";
  if (out.empty() || out == "-") {
    std::cout << text;
    return 0;
  }
  std::ofstream file(out);
  if (!(file << text)) Fail("{}: cannot be written", out);
  std::cerr << fmt::format("wrote {}\n", out);
  return 0;
}

}  // namespace

void RegisterImageCommands(CLI::App& app, Context& ctx) {
  auto json = std::make_shared<bool>(false);
  CLI::App* list = app.add_subcommand(
      "images", "List the posed images (aligned SfM images, added and resectioned ones)");
  list->add_flag("--json", *json,
                 "Each image in the camera file format, plus source, center, heading and tilt");
  list->callback([&ctx, json] { ctx.action = [&ctx, json] { return RunList(ctx, *json); }; });

  CLI::App* image =
      app.add_subcommand("image", "Add or export one posed image (camera file format)");
  image->require_subcommand(1);
  image->footer(
      "\nThe camera file (COLMAP conventions):\n"
      "  {\"name\": ..., \"width\": W, \"height\": H, \"model\": "
      "\"PINHOLE\"|\"SIMPLE_PINHOLE\"|\"SIMPLE_RADIAL\"|\"RADIAL\"|\"OPENCV\",\n"
      "   \"params\": [...], \"qvec\": [qw, qx, qy, qz], \"tvec\": [tx, ty, tz], \"crs\": "
      "\"EPSG:N\"}\n"
      "  x_cam = R(qvec) * x_map + tvec, x_map in project CRS coordinates; x right, y down, z "
      "forward.");
  auto add_file = std::make_shared<std::string>();
  auto replace = std::make_shared<bool>(false);
  CLI::App* add =
      image->add_subcommand("add", "Add a posed image from a camera file (source 'manual')");
  add->add_option("CAMERA.json", *add_file, "Camera file")->required()->check(CLI::ExistingFile);
  add->add_flag("--replace", *replace, "Swap a manual image of the same name");
  add->callback([&ctx, add_file, replace] {
    ctx.action = [&ctx, add_file, replace] { return RunAdd(ctx, *add_file, *replace); };
  });

  auto name = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  CLI::App* exp = image->add_subcommand("export", "Write a posed image as a camera file");
  exp->add_option(
         "NAME", *name,
         "Image name, or SOURCE/NAME when several sources have it (sfm:campus/img_0001.jpg)")
      ->required();
  exp->add_option("-o,--out", *out, "Output file (default: standard output)");
  exp->callback([&ctx, name, out] {
    ctx.action = [&ctx, name, out] { return RunExport(ctx, *name, *out); };
  });
}

}  // namespace geolift::cli

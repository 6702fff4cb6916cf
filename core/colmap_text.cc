#include "core/colmap_text.h"

#include <fmt/format.h>
#include <unistd.h>

#include <cmath>
#include <fstream>
#include <system_error>

#include "core/error.h"

namespace fs = std::filesystem;

namespace geolift {

namespace {

// 17 significant digits: every double reads back as itself.
std::string Num(double v, const std::string& where) {
  if (!std::isfinite(v)) Fail("{}: a value is not finite ({})", where, v);
  return fmt::format("{:.17g}", v);
}

}  // namespace

void WriteTextFileAtomically(const fs::path& path, const std::string& text) {
  const fs::path tmp = path.parent_path() / fmt::format(".{}.tmp-{}", path.filename().string(),
                                                        static_cast<long>(::getpid()));
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) Fail("cannot write {}", tmp.string());
    out << text;
    out.flush();
    if (!out) {
      std::error_code ec;
      fs::remove(tmp, ec);
      Fail("cannot write {} (disk full?)", path.string());
    }
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    Fail("cannot write {}: renaming its temporary file failed: {}", path.string(), ec.message());
  }
}

namespace {

std::string CamerasText(const fs::path& file, const ColmapTextModel& model) {
  std::string out = fmt::format(
      "# Camera list with one line of data per camera:\n"
      "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
      "# Number of cameras: {}\n",
      model.cameras.size());
  for (const ColmapCameraRow& c : model.cameras) {
    const std::string where = fmt::format("{}: camera {}", file.string(), c.camera_id);
    if (c.width_px <= 0 || c.height_px <= 0) Fail("{}: the image size is unknown", where);
    out += fmt::format("{} {} {} {}", c.camera_id, c.model, c.width_px, c.height_px);
    for (double p : c.params) out += " " + Num(p, where);
    out += "\n";
  }
  return out;
}

std::string ImagesText(const fs::path& file, const ColmapTextModel& model) {
  size_t observations = 0;
  for (const ColmapImageRow& i : model.images) observations += i.points2d.size();
  std::string out = fmt::format(
      "# Image list with two lines of data per image:\n"
      "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
      "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
      "# Number of images: {}, mean observations per image: {}\n",
      model.images.size(),
      model.images.empty() ? 0.0 : static_cast<double>(observations) / model.images.size());
  for (const ColmapImageRow& i : model.images) {
    const std::string where = fmt::format("{}: image {} ({})", file.string(), i.image_id, i.name);
    if (i.name.empty() || i.name.find_first_of(" \t\r\n") != std::string::npos) {
      Fail("{}: COLMAP's text format cannot hold an image name that is empty or has white space",
           where);
    }
    out += fmt::format("{} {} {} {} {} {} {} {} {} {}\n", i.image_id, Num(i.qvec[0], where),
                       Num(i.qvec[1], where), Num(i.qvec[2], where), Num(i.qvec[3], where),
                       Num(i.tvec.x(), where), Num(i.tvec.y(), where), Num(i.tvec.z(), where),
                       i.camera_id, i.name);
    std::string line;
    for (const ColmapPoint2D& p : i.points2d) {
      if (!line.empty()) line += ' ';
      line += Num(p.x_px, where) + " " + Num(p.y_px, where) + " " + std::to_string(p.point3d_id);
    }
    out += line + "\n";
  }
  return out;
}

std::string PointsText(const fs::path& file, const ColmapTextModel& model) {
  size_t elements = 0;
  for (const ColmapPoint3DRow& p : model.points) elements += p.track.size();
  std::string out = fmt::format(
      "# 3D point list with one line of data per point:\n"
      "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
      "# Number of points: {}, mean track length: {}\n",
      model.points.size(),
      model.points.empty() ? 0.0 : static_cast<double>(elements) / model.points.size());
  for (const ColmapPoint3DRow& p : model.points) {
    const std::string where = fmt::format("{}: point {}", file.string(), p.point_id);
    out += fmt::format("{} {} {} {} {} {} {} {}", p.point_id, Num(p.xyz.x(), where),
                       Num(p.xyz.y(), where), Num(p.xyz.z(), where), p.rgb[0], p.rgb[1], p.rgb[2],
                       Num(p.error_px, where));
    for (const ColmapTrackElement& t : p.track)
      out += fmt::format(" {} {}", t.image_id, t.point2d_idx);
    out += "\n";
  }
  return out;
}

}  // namespace

void WriteColmapText(const fs::path& dir, const ColmapTextModel& model) {
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    Fail("cannot write a COLMAP model into {}: it is not a directory", dir.string());
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir))
    Fail("cannot create the directory {}: {}", dir.string(), ec.message());
  // Every file is made in memory first: a bad value fails before anything is replaced.
  const std::string cameras = CamerasText(dir / "cameras.txt", model);
  const std::string images = ImagesText(dir / "images.txt", model);
  const std::string points = PointsText(dir / "points3D.txt", model);
  WriteTextFileAtomically(dir / "cameras.txt", cameras);
  WriteTextFileAtomically(dir / "images.txt", images);
  WriteTextFileAtomically(dir / "points3D.txt", points);
}

}  // namespace geolift

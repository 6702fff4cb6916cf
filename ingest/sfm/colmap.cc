// COLMAP sparse models: cameras/images/points3D as .txt or .bin
// (https://colmap.github.io/format.html). Both encodings fill the same ColmapModel, which is then
// cross-checked (every camera, image and track reference resolves; every 2D point with a 3D point
// appears in that point's track and vice versa) and turned into a Reconstruction.
#include <limits>
#include <unordered_map>

#include "core/error.h"
#include "ingest/sfm/byte_reader.h"
#include "ingest/sfm/readers.h"

namespace geolift::ingest::sfm_internal {

namespace {

struct Keypoint {
  double x_px = 0;
  double y_px = 0;
  std::optional<int64_t> point3d_id;  // the 3D point it observes, if any
  bool in_track = false;              // set while checking the tracks
};

struct ImageEntry {
  SfmImage image;
  std::vector<Keypoint> keypoints;
  // Text: the line number of the POINTS2D line. Binary: the byte offset of the first point2D.
  uint64_t keypoints_location = 0;
};

struct ColmapModel {
  bool binary = false;
  std::string cameras_file, images_file, points_file;  // paths, to say where
  std::string cameras_name, images_name, points_name;  // file names, to say which file lacks what
  std::vector<SfmCamera> cameras;
  std::unordered_map<int64_t, size_t> camera_index;
  std::vector<ImageEntry> images;
  std::unordered_map<int64_t, size_t> image_index;
  std::vector<SfmPoint> points;
  std::unordered_map<int64_t, size_t> point_index;

  // Where keypoint `k` of image `entry` was read: "images.txt:12 (image 5, point2D 3)" or
  // "images.bin: byte 1234 (image 5, point2D 3)".
  std::string KeypointWhere(const ImageEntry& entry, size_t k) const {
    if (binary) {
      return fmt::format("{}: byte {} (image {}, point2D {})", images_file,
                         entry.keypoints_location + 24 * k, entry.image.image_id, k);
    }
    return fmt::format("{}:{} (image {}, point2D {})", images_file, entry.keypoints_location,
                       entry.image.image_id, k);
  }
};

// Validates a camera's model, parameter count, size and values; `where` prefixes messages.
void CheckCamera(const SfmCamera& camera, const std::string& where) {
  const std::optional<int> expected = ColmapModelParamCount(camera.model);
  if (!expected)
    Fail("{}: camera {}: unknown camera model \"{}\"", where, camera.camera_id, camera.model);
  if (static_cast<int>(camera.params.size()) != *expected) {
    Fail("{}: camera {}: model {} takes {} parameters, but {} are given", where, camera.camera_id,
         camera.model, *expected, camera.params.size());
  }
  for (size_t i = 0; i < camera.params.size(); ++i) {
    if (!std::isfinite(camera.params[i])) {
      Fail("{}: camera {}: parameter {} is {}", where, camera.camera_id, i, Num(camera.params[i]));
    }
  }
  if (camera.width.value_or(0) <= 0 || camera.height.value_or(0) <= 0) {
    Fail("{}: camera {}: the image size must be positive, got {}x{}", where, camera.camera_id,
         camera.width.value_or(0), camera.height.value_or(0));
  }
}

void AddCamera(ColmapModel& model, SfmCamera camera, const std::string& where) {
  CheckCamera(camera, where);
  if (!model.camera_index.emplace(camera.camera_id, model.cameras.size()).second) {
    Fail("{}: duplicate camera id {}", where, camera.camera_id);
  }
  model.cameras.push_back(std::move(camera));
}

// Checks the pose and the camera reference; normalises the quaternion.
void AddImage(ColmapModel& model, ImageEntry entry, double qw, double qx, double qy, double qz,
              const std::string& where) {
  SfmImage& image = entry.image;
  const std::optional<Eigen::Quaterniond> q = NormalizedQuaternion(qw, qx, qy, qz);
  if (!q) {
    Fail("{}: image {}: the rotation quaternion ({}, {}, {}, {}) cannot be normalised", where,
         image.image_id, Num(qw), Num(qx), Num(qy), Num(qz));
  }
  image.cam_from_world_rotation = *q;
  if (!image.cam_from_world_translation.allFinite()) {
    Fail("{}: image {}: the translation ({}, {}, {}) is not finite", where, image.image_id,
         Num(image.cam_from_world_translation.x()), Num(image.cam_from_world_translation.y()),
         Num(image.cam_from_world_translation.z()));
  }
  if (!model.camera_index.count(image.camera_id)) {
    Fail("{}: image {} refers to camera {}, which {} does not have", where, image.image_id,
         image.camera_id, model.cameras_name);
  }
  if (!model.image_index.emplace(image.image_id, model.images.size()).second) {
    Fail("{}: duplicate image id {}", where, image.image_id);
  }
  model.images.push_back(std::move(entry));
}

// A keypoint from its file values; COLMAP writes point3D id -1 (UINT64_MAX in binary) for none.
Keypoint MakeKeypoint(double x_px, double y_px, int64_t point3d_id, int64_t image_id, size_t k,
                      const std::string& where) {
  if (!std::isfinite(x_px) || !std::isfinite(y_px)) {
    Fail("{}: image {}: point2D {} has coordinates ({}, {})", where, image_id, k, Num(x_px),
         Num(y_px));
  }
  if (point3d_id < -1) {
    Fail("{}: image {}: point2D {} has point3D id {} (expected -1 or an id)", where, image_id, k,
         point3d_id);
  }
  Keypoint kp;
  kp.x_px = x_px;
  kp.y_px = y_px;
  if (point3d_id != -1) kp.point3d_id = point3d_id;
  return kp;
}

// Checks a 3D point's values and its track against the images, marking the keypoints it claims.
void AddPoint(ColmapModel& model, SfmPoint point,
              const std::vector<std::pair<int64_t, int64_t>>& track, const std::string& where) {
  if (!point.xyz.allFinite()) {
    Fail("{}: point {} has coordinates ({}, {}, {})", where, point.point_id, Num(point.xyz.x()),
         Num(point.xyz.y()), Num(point.xyz.z()));
  }
  if (point.error && !std::isfinite(*point.error)) {
    Fail("{}: point {} has reprojection error {}", where, point.point_id, Num(*point.error));
  }
  if (!model.point_index.emplace(point.point_id, model.points.size()).second) {
    Fail("{}: duplicate point3D id {}", where, point.point_id);
  }
  for (size_t t = 0; t < track.size(); ++t) {
    const auto [image_id, point2d_idx] = track[t];
    const auto it = model.image_index.find(image_id);
    if (it == model.image_index.end()) {
      Fail("{}: point {}: track element {} refers to image {}, which {} does not have", where,
           point.point_id, t, image_id, model.images_name);
    }
    ImageEntry& entry = model.images[it->second];
    if (point2d_idx < 0 || point2d_idx >= static_cast<int64_t>(entry.keypoints.size())) {
      Fail(
          "{}: point {}: track element {} refers to point2D {} of image {}, which has only {} "
          "points2D",
          where, point.point_id, t, point2d_idx, image_id, entry.keypoints.size());
    }
    Keypoint& kp = entry.keypoints[point2d_idx];
    if (kp.point3d_id != point.point_id) {
      Fail(
          "{}: point {}: track element {} is image {} point2D {}, but {} assigns that point2D to "
          "{}",
          where, point.point_id, t, image_id, point2d_idx, model.images_name,
          kp.point3d_id ? fmt::format("point {}", *kp.point3d_id) : std::string("no 3D point"));
    }
    if (kp.in_track) {
      Fail("{}: point {}: track element {} repeats image {} point2D {}", where, point.point_id, t,
           image_id, point2d_idx);
    }
    kp.in_track = true;
  }
  point.track_length = static_cast<int32_t>(track.size());
  model.points.push_back(std::move(point));
}

// Every keypoint with a 3D point must have been claimed by that point's track.
Reconstruction Finish(ColmapModel& model) {
  Reconstruction out;
  out.format = "colmap";
  for (const ImageEntry& entry : model.images) {
    for (size_t k = 0; k < entry.keypoints.size(); ++k) {
      const Keypoint& kp = entry.keypoints[k];
      if (!kp.point3d_id) continue;
      if (!kp.in_track) {
        if (!model.point_index.count(*kp.point3d_id)) {
          Fail("{}: refers to 3D point {}, which {} does not have", model.KeypointWhere(entry, k),
               *kp.point3d_id, model.points_name);
        }
        Fail("{}: refers to 3D point {}, but that point's track in {} does not list it",
             model.KeypointWhere(entry, k), *kp.point3d_id, model.points_name);
      }
      out.observations.push_back(
          {entry.image.image_id, static_cast<int32_t>(k), kp.x_px, kp.y_px, *kp.point3d_id});
    }
  }
  out.cameras = std::move(model.cameras);
  out.images.reserve(model.images.size());
  for (ImageEntry& entry : model.images) out.images.push_back(std::move(entry.image));
  out.points = std::make_unique<VectorPointSource>(std::move(model.points));
  return out;
}

// --- Text --------------------------------------------------------------------------------------

// Parses tokens[i] as T or fails naming the field.
template <typename T>
T Field(const std::vector<std::string_view>& tokens, size_t i, const char* what,
        const std::string& where) {
  T value{};
  if (i >= tokens.size()) Fail("{}: the line ends before {}", where, what);
  if (!ParseNumber(tokens[i], value)) {
    Fail("{}: cannot parse {} from \"{}\"", where, what, tokens[i]);
  }
  return value;
}

std::string LineWhere(const std::string& file, const TextLines& lines) {
  return fmt::format("{}:{}", file, lines.line_number());
}

void ReadCamerasText(ColmapModel& model, std::string_view text) {
  TextLines lines(text);
  std::string_view line;
  std::vector<std::string_view> tokens;
  while (lines.NextContent(line)) {
    const std::string where = LineWhere(model.cameras_file, lines);
    SplitWhitespace(line, tokens);
    if (tokens.size() < 4) {
      Fail("{}: expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[], got \"{}\"", where, line);
    }
    SfmCamera camera;
    camera.camera_id = Field<int64_t>(tokens, 0, "CAMERA_ID", where);
    camera.model = std::string(tokens[1]);
    camera.width = Field<int>(tokens, 2, "WIDTH", where);
    camera.height = Field<int>(tokens, 3, "HEIGHT", where);
    for (size_t i = 4; i < tokens.size(); ++i) {
      camera.params.push_back(Field<double>(tokens, i, "a camera parameter", where));
    }
    AddCamera(model, std::move(camera), where);
  }
}

void ReadImagesText(ColmapModel& model, std::string_view text) {
  TextLines lines(text);
  std::string_view line;
  std::vector<std::string_view> tokens;
  while (lines.NextContent(line)) {
    const std::string where = LineWhere(model.images_file, lines);
    SplitWhitespace(line, tokens);
    if (tokens.size() < 10) {
      Fail("{}: expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, got \"{}\"", where, line);
    }
    ImageEntry entry;
    SfmImage& image = entry.image;
    image.image_id = Field<int64_t>(tokens, 0, "IMAGE_ID", where);
    const double qw = Field<double>(tokens, 1, "QW", where);
    const double qx = Field<double>(tokens, 2, "QX", where);
    const double qy = Field<double>(tokens, 3, "QY", where);
    const double qz = Field<double>(tokens, 4, "QZ", where);
    image.cam_from_world_translation = {Field<double>(tokens, 5, "TX", where),
                                        Field<double>(tokens, 6, "TY", where),
                                        Field<double>(tokens, 7, "TZ", where)};
    image.camera_id = Field<int64_t>(tokens, 8, "CAMERA_ID", where);
    // The name is the rest of the line, so that names with spaces survive.
    image.name = std::string(Trim(line.substr(tokens[9].data() - line.data())));

    // The POINTS2D line follows directly (it is empty for an image without points).
    std::string_view points_line;
    if (!lines.Next(points_line)) {
      Fail("{}: image {}: the file ends before its POINTS2D line", where, image.image_id);
    }
    const std::string points_where = LineWhere(model.images_file, lines);
    entry.keypoints_location = lines.line_number();
    SplitWhitespace(points_line, tokens);
    if (tokens.size() % 3 != 0) {
      Fail("{}: image {}: POINTS2D must be X Y POINT3D_ID triples, got {} values", points_where,
           image.image_id, tokens.size());
    }
    entry.keypoints.reserve(tokens.size() / 3);
    for (size_t i = 0; i < tokens.size(); i += 3) {
      const double x_px = Field<double>(tokens, i, "X", points_where);
      const double y_px = Field<double>(tokens, i + 1, "Y", points_where);
      const int64_t point3d_id = Field<int64_t>(tokens, i + 2, "POINT3D_ID", points_where);
      entry.keypoints.push_back(MakeKeypoint(x_px, y_px, point3d_id, image.image_id,
                                             entry.keypoints.size(), points_where));
    }
    AddImage(model, std::move(entry), qw, qx, qy, qz, where);
  }
}

void ReadPointsText(ColmapModel& model, std::string_view text) {
  TextLines lines(text);
  std::string_view line;
  std::vector<std::string_view> tokens;
  std::vector<std::pair<int64_t, int64_t>> track;
  while (lines.NextContent(line)) {
    const std::string where = LineWhere(model.points_file, lines);
    SplitWhitespace(line, tokens);
    if (tokens.size() < 8 || (tokens.size() - 8) % 2 != 0) {
      Fail(
          "{}: expected POINT3D_ID X Y Z R G B ERROR followed by IMAGE_ID POINT2D_IDX pairs, got "
          "{} values",
          where, tokens.size());
    }
    SfmPoint point;
    point.point_id = Field<int64_t>(tokens, 0, "POINT3D_ID", where);
    if (point.point_id < 0) Fail("{}: negative point3D id {}", where, point.point_id);
    point.xyz = {Field<double>(tokens, 1, "X", where), Field<double>(tokens, 2, "Y", where),
                 Field<double>(tokens, 3, "Z", where)};
    std::array<uint8_t, 3> rgb;
    for (int c = 0; c < 3; ++c) {
      const int v = Field<int>(tokens, 4 + c, "a colour component (R, G or B)", where);
      if (v < 0 || v > 255)
        Fail("{}: point {}: colour component {} is outside 0-255", where, point.point_id, v);
      rgb[c] = static_cast<uint8_t>(v);
    }
    point.rgb = rgb;
    const double error = Field<double>(tokens, 7, "ERROR", where);
    if (!std::isfinite(error))
      Fail("{}: point {} has reprojection error {}", where, point.point_id, Num(error));
    if (error >= 0) point.error = static_cast<float>(error);  // COLMAP writes -1 for "unknown"
    track.clear();
    for (size_t i = 8; i < tokens.size(); i += 2) {
      track.emplace_back(Field<int64_t>(tokens, i, "IMAGE_ID", where),
                         Field<int64_t>(tokens, i + 1, "POINT2D_IDX", where));
    }
    AddPoint(model, std::move(point), track, where);
  }
}

// --- Binary ------------------------------------------------------------------------------------

std::string ByteWhere(const std::string& file, uint64_t offset) {
  return fmt::format("{}: byte {}", file, offset);
}

void ReadCamerasBinary(ColmapModel& model, std::string_view data) {
  ByteReader in(data, model.cameras_file);
  const uint64_t count = in.Read<uint64_t>("camera count");
  in.CheckCount(count, 24, "cameras");
  for (uint64_t i = 0; i < count; ++i) {
    const uint64_t start = in.offset();
    in.SetRecord("camera index", static_cast<int64_t>(i));
    SfmCamera camera;
    camera.camera_id = in.Read<uint32_t>("camera id");
    in.SetRecord("camera", camera.camera_id);
    const int32_t model_id = in.Read<int32_t>("model id");
    const uint64_t width = in.Read<uint64_t>("width");
    const uint64_t height = in.Read<uint64_t>("height");
    const std::optional<std::string> name = ColmapModelName(model_id);
    if (!name) in.FailAt(start, fmt::format("unknown camera model id {}", model_id));
    camera.model = *name;
    if (width > static_cast<uint64_t>(std::numeric_limits<int>::max()) ||
        height > static_cast<uint64_t>(std::numeric_limits<int>::max())) {
      in.FailAt(start, fmt::format("implausible image size {}x{}", width, height));
    }
    camera.width = static_cast<int>(width);
    camera.height = static_cast<int>(height);
    const int num_params = *ColmapModelParamCount(camera.model);
    for (int p = 0; p < num_params; ++p) camera.params.push_back(in.Read<double>("parameters"));
    AddCamera(model, std::move(camera), ByteWhere(model.cameras_file, start));
  }
  if (!in.AtEnd()) {
    in.ClearRecord();
    in.FailAt(in.offset(),
              fmt::format("{} bytes follow the last of the {} cameras", in.remaining(), count));
  }
}

void ReadImagesBinary(ColmapModel& model, std::string_view data) {
  ByteReader in(data, model.images_file);
  const uint64_t count = in.Read<uint64_t>("image count");
  in.CheckCount(count, 4 + 7 * 8 + 4 + 1 + 8, "images");
  for (uint64_t i = 0; i < count; ++i) {
    const uint64_t start = in.offset();
    in.SetRecord("image index", static_cast<int64_t>(i));
    ImageEntry entry;
    SfmImage& image = entry.image;
    image.image_id = in.Read<uint32_t>("image id");
    in.SetRecord("image", image.image_id);
    const double qw = in.Read<double>("rotation");
    const double qx = in.Read<double>("rotation");
    const double qy = in.Read<double>("rotation");
    const double qz = in.Read<double>("rotation");
    const double tx = in.Read<double>("translation");
    const double ty = in.Read<double>("translation");
    const double tz = in.Read<double>("translation");
    image.cam_from_world_translation = {tx, ty, tz};
    image.camera_id = in.Read<uint32_t>("camera id");
    image.name = in.ReadCString("image name");
    const uint64_t num_points2d_at = in.offset();
    const uint64_t num_points2d = in.Read<uint64_t>("points2D count");
    in.CheckCount(num_points2d, 24, "points2D");
    if (num_points2d > static_cast<uint64_t>(std::numeric_limits<int32_t>::max())) {
      in.FailAt(num_points2d_at, fmt::format("{} points2D is more than supported", num_points2d));
    }
    entry.keypoints_location = in.offset();
    entry.keypoints.reserve(num_points2d);
    for (uint64_t k = 0; k < num_points2d; ++k) {
      const uint64_t at = in.offset();
      const double x_px = in.Read<double>("point2D");
      const double y_px = in.Read<double>("point2D");
      const int64_t point3d_id = in.Read<int64_t>("point2D");
      entry.keypoints.push_back(MakeKeypoint(x_px, y_px, point3d_id, image.image_id, k,
                                             ByteWhere(model.images_file, at)));
    }
    AddImage(model, std::move(entry), qw, qx, qy, qz, ByteWhere(model.images_file, start));
  }
  if (!in.AtEnd()) {
    in.ClearRecord();
    in.FailAt(in.offset(),
              fmt::format("{} bytes follow the last of the {} images", in.remaining(), count));
  }
}

void ReadPointsBinary(ColmapModel& model, std::string_view data) {
  ByteReader in(data, model.points_file);
  const uint64_t count = in.Read<uint64_t>("point count");
  in.CheckCount(count, 8 + 24 + 3 + 8 + 8, "points3D");
  model.points.reserve(count);
  std::vector<std::pair<int64_t, int64_t>> track;
  for (uint64_t i = 0; i < count; ++i) {
    const uint64_t start = in.offset();
    in.SetRecord("point index", static_cast<int64_t>(i));
    const uint64_t id = in.Read<uint64_t>("point3D id");
    if (id > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
      in.FailAt(start, fmt::format("point3D id {} is out of range", id));
    }
    SfmPoint point;
    point.point_id = static_cast<int64_t>(id);
    in.SetRecord("point", point.point_id);
    point.xyz.x() = in.Read<double>("coordinates");
    point.xyz.y() = in.Read<double>("coordinates");
    point.xyz.z() = in.Read<double>("coordinates");
    std::array<uint8_t, 3> rgb;
    for (auto& c : rgb) c = in.Read<uint8_t>("colour");
    point.rgb = rgb;
    const double error = in.Read<double>("reprojection error");
    if (!std::isfinite(error)) in.FailAt(start, fmt::format("reprojection error {}", Num(error)));
    if (error >= 0) point.error = static_cast<float>(error);
    const uint64_t track_length_at = in.offset();
    const uint64_t track_length = in.Read<uint64_t>("track length");
    in.CheckCount(track_length, 8, "track elements");
    if (track_length > static_cast<uint64_t>(std::numeric_limits<int32_t>::max())) {
      in.FailAt(track_length_at, fmt::format("track length {} is out of range", track_length));
    }
    track.resize(track_length);
    for (auto& [image_id, point2d_idx] : track) {
      image_id = in.Read<uint32_t>("track");
      point2d_idx = in.Read<uint32_t>("track");
    }
    AddPoint(model, std::move(point), track, ByteWhere(model.points_file, start));
  }
  if (!in.AtEnd()) {
    in.ClearRecord();
    in.FailAt(in.offset(),
              fmt::format("{} bytes follow the last of the {} points", in.remaining(), count));
  }
}

}  // namespace

Reconstruction ReadColmap(const fs::path& model_dir) {
  const std::optional<ColmapModelFiles> files = FindColmapModelIn(model_dir);
  if (!files) {
    Fail(
        "{}: not a COLMAP model directory: it needs cameras, images and points3D, all .bin or "
        "all .txt",
        model_dir.string());
  }
  const char* ext = files->binary ? ".bin" : ".txt";
  const fs::path cameras_path = model_dir / (std::string("cameras") + ext);
  const fs::path images_path = model_dir / (std::string("images") + ext);
  const fs::path points_path = model_dir / (std::string("points3D") + ext);

  ColmapModel model;
  model.binary = files->binary;
  model.cameras_file = cameras_path.string();
  model.images_file = images_path.string();
  model.points_file = points_path.string();
  model.cameras_name = cameras_path.filename().string();
  model.images_name = images_path.filename().string();
  model.points_name = points_path.filename().string();
  {
    const std::string data = ReadWholeFile(cameras_path);
    files->binary ? ReadCamerasBinary(model, data) : ReadCamerasText(model, data);
  }
  {
    const std::string data = ReadWholeFile(images_path);
    files->binary ? ReadImagesBinary(model, data) : ReadImagesText(model, data);
  }
  {
    const std::string data = ReadWholeFile(points_path);
    files->binary ? ReadPointsBinary(model, data) : ReadPointsText(model, data);
  }
  Reconstruction out = Finish(model);
  out.source_files = {cameras_path, images_path, points_path};
  out.model_dir = model_dir;
  return out;
}

}  // namespace geolift::ingest::sfm_internal

// Bundler v0.3 (bundle.out plus list.txt), https://www.cs.cornell.edu/~snavely/bundler/.
//
// bundle.out: "# Bundle file v0.3", "num_cameras num_points", per camera "f k1 k2", three rows of
// R and t, per point its position, colour and view list "n (camera key x y)*n". Cameras with
// f == 0 were not registered and give no image; image_id = camera_id = the camera's index in the
// file. Bundler's camera looks down -z with y up: R' = diag(1,-1,-1) R and t' = diag(1,-1,-1) t
// give COLMAP's convention. Model RADIAL (f, cx, cy, k1, k2), Bundler's distortion being COLMAP's.
// Observations are relative to the image centre with y up: x_px = x + w/2, y_px = h/2 - y, with the
// size read from the image's JPEG SOF or PNG IHDR header. When an image cannot be found, its size
// is unknown: width/height stay unset, cx = cy = 0 and observations are (x, -y) (a warning).
// list.txt (image names, the first field of each line) is looked for beside bundle.out and in its
// parent directory; images relative to list.txt's directory, bundle.out's, and its parent.
#include <algorithm>
#include <limits>

#include "core/error.h"
#include "ingest/sfm/byte_reader.h"
#include "ingest/sfm/readers.h"

namespace geolift::ingest::sfm_internal {

namespace {

// Whitespace-separated tokens across lines, with the line of the last token.
class Tokens {
 public:
  Tokens(std::string_view text, std::string file) : text_(text), file_(std::move(file)) {}

  std::string_view Next(const char* what) {
    while (pos_ < text_.size() && IsSpace(text_[pos_])) {
      if (text_[pos_] == '\n') ++line_;
      ++pos_;
    }
    if (pos_ >= text_.size()) Fail("{}:{}: the file ends before {}", file_, line_, what);
    const size_t start = pos_;
    while (pos_ < text_.size() && !IsSpace(text_[pos_])) ++pos_;
    return text_.substr(start, pos_ - start);
  }

  template <typename T>
  T Number(const char* what) {
    const std::string_view token = Next(what);
    T value{};
    if (!ParseNumber(token, value))
      Fail("{}:{}: cannot parse {} from \"{}\"", file_, line_, what, token);
    if constexpr (std::is_floating_point_v<T>) {
      if (!std::isfinite(value)) Fail("{}:{}: {} is {}", file_, line_, what, token);
    }
    return value;
  }

  // Skips the first line (the "# Bundle file" comment).
  std::string_view FirstLine() {
    const size_t nl = text_.find('\n');
    const std::string_view line = text_.substr(0, nl);
    pos_ = nl == std::string_view::npos ? text_.size() : nl + 1;
    line_ = 2;
    return line;
  }

  int64_t line() const { return line_; }
  size_t remaining() const { return text_.size() - pos_; }
  std::string Where() const { return fmt::format("{}:{}", file_, line_); }

 private:
  std::string_view text_;
  std::string file_;
  size_t pos_ = 0;
  int64_t line_ = 1;
};

struct BundlerCamera {
  double focal = 0, k1 = 0, k2 = 0;
  Eigen::Matrix3d rotation;
  Eigen::Vector3d translation;
  int64_t line = 0;
};

// Width and height from a PNG IHDR or a JPEG SOF header; nullopt for anything else.
std::optional<std::pair<int, int>> ReadImageSize(const fs::path& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return std::nullopt;  // a FIFO would block the open
  std::unique_ptr<std::FILE, FileCloser> file(std::fopen(path.c_str(), "rb"));
  if (!file) return std::nullopt;
  unsigned char head[24];
  const size_t n = std::fread(head, 1, sizeof(head), file.get());
  static constexpr unsigned char kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (n >= 24 && std::equal(kPng, kPng + 8, head) && std::equal(head + 12, head + 16, "IHDR")) {
    const uint32_t w = LoadBigEndian<uint32_t>(reinterpret_cast<const char*>(head + 16));
    const uint32_t h = LoadBigEndian<uint32_t>(reinterpret_cast<const char*>(head + 20));
    if (w == 0 || h == 0 || w > 1000000 || h > 1000000) return std::nullopt;
    return std::pair<int, int>(static_cast<int>(w), static_cast<int>(h));
  }
  if (n < 2 || head[0] != 0xff || head[1] != 0xd8) return std::nullopt;
  // JPEG: walk the segments up to a start-of-frame marker.
  if (std::fseek(file.get(), 2, SEEK_SET) != 0) return std::nullopt;
  for (int segment = 0; segment < 10000; ++segment) {
    int c = std::fgetc(file.get());
    if (c != 0xff) return std::nullopt;
    while (c == 0xff) c = std::fgetc(file.get());  // fill bytes
    if (c == EOF) return std::nullopt;
    const int marker = c;
    if (marker == 0x01 || (marker >= 0xd0 && marker <= 0xd7)) continue;  // no length
    if (marker == 0xd9 || marker == 0xda) return std::nullopt;  // end of image, start of scan
    unsigned char len_bytes[2];
    if (std::fread(len_bytes, 1, 2, file.get()) != 2) return std::nullopt;
    const int length = (len_bytes[0] << 8) | len_bytes[1];
    if (length < 2) return std::nullopt;
    const bool sof =
        marker >= 0xc0 && marker <= 0xcf && marker != 0xc4 && marker != 0xc8 && marker != 0xcc;
    if (sof) {
      unsigned char frame[5];
      if (length < 7 || std::fread(frame, 1, 5, file.get()) != 5) return std::nullopt;
      const int h = (frame[1] << 8) | frame[2];
      const int w = (frame[3] << 8) | frame[4];
      if (w == 0 || h == 0) return std::nullopt;
      return std::pair<int, int>(w, h);
    }
    if (std::fseek(file.get(), length - 2, SEEK_CUR) != 0) return std::nullopt;
  }
  return std::nullopt;
}

std::optional<fs::path> FindFile(const std::vector<fs::path>& dirs, const fs::path& name) {
  std::error_code ec;
  if (name.is_absolute()) {
    if (fs::is_regular_file(name, ec)) return name;
    return std::nullopt;
  }
  for (const fs::path& dir : dirs) {
    if (fs::is_regular_file(dir / name, ec)) return dir / name;
  }
  return std::nullopt;
}

}  // namespace

Reconstruction ReadBundler(const fs::path& bundle_out) {
  const std::string file = bundle_out.string();
  const std::string text = ReadWholeFile(bundle_out);
  Reconstruction out;
  out.format = "bundler";
  out.source_files = {bundle_out};

  Tokens tokens(text, file);
  const std::string_view first = Trim(tokens.FirstLine());
  if (first.rfind("# Bundle file", 0) != 0) {
    Fail("{}: not a Bundler file ({}; a Bundler file starts with \"# Bundle file v0.3\")", file,
         DescribeStart(text));
  }
  if (first != "# Bundle file v0.3") {
    out.warnings.push_back(
        fmt::format("{}: the header is \"{}\"; reading it as v0.3", file, first));
  }
  const int64_t num_cameras = tokens.Number<int64_t>("the camera count");
  const int64_t num_points = tokens.Number<int64_t>("the point count");
  const std::string counts_where = tokens.Where();
  // A camera takes 15 numbers and a point at least 7, each at least 2 bytes with its separator.
  if (num_cameras < 0 || num_points < 0 ||
      static_cast<uint64_t>(num_cameras) > tokens.remaining() / 30 ||
      static_cast<uint64_t>(num_points) > tokens.remaining() / 14) {
    Fail("{}: {} cameras and {} points cannot fit in the {} bytes that follow", counts_where,
         num_cameras, num_points, tokens.remaining());
  }

  // Cameras.
  std::vector<BundlerCamera> cameras(static_cast<size_t>(num_cameras));
  for (int64_t i = 0; i < num_cameras; ++i) {
    BundlerCamera& c = cameras[i];
    c.focal = tokens.Number<double>("the focal length");
    c.line = tokens.line();
    c.k1 = tokens.Number<double>("k1");
    c.k2 = tokens.Number<double>("k2");
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) c.rotation(r, k) = tokens.Number<double>("a rotation element");
    }
    for (int k = 0; k < 3; ++k) c.translation[k] = tokens.Number<double>("a translation element");
  }

  // Image names from list.txt.
  std::vector<fs::path> search_dirs;
  std::vector<std::string> names(cameras.size());
  const fs::path bundle_dir = bundle_out.parent_path();
  const std::optional<fs::path> list = FindFile(
      {bundle_dir, bundle_dir.empty() ? fs::path("..") : bundle_dir.parent_path()}, "list.txt");
  if (list) {
    out.source_files.push_back(*list);
    search_dirs.push_back(list->parent_path());
    const std::string list_text = ReadWholeFile(*list);
    TextLines lines(list_text);
    std::string_view line;
    std::vector<std::string_view> fields;
    std::vector<std::string> listed;
    while (lines.Next(line)) {
      SplitWhitespace(line, fields);
      listed.emplace_back(fields.empty() ? std::string() : std::string(fields[0]));
    }
    while (!listed.empty() && listed.back().empty()) listed.pop_back();
    if (listed.size() < cameras.size()) {
      Fail("{}: names {} images, but {} has {} cameras", list->string(), listed.size(), file,
           cameras.size());
    }
    if (listed.size() > cameras.size()) {
      out.warnings.push_back(
          fmt::format("{}: names {} images, but {} has only {} cameras; the "
                      "extra names are ignored",
                      list->string(), listed.size(), file, cameras.size()));
    }
    for (size_t i = 0; i < cameras.size(); ++i) {
      if (listed[i].empty())
        Fail("{}:{}: an empty line where an image name belongs", list->string(), i + 1);
      names[i] = listed[i];
    }
  } else {
    out.warnings.push_back(
        fmt::format("{}: no list.txt beside it or in its parent directory; "
                    "images are named by camera index",
                    file));
    for (size_t i = 0; i < cameras.size(); ++i) names[i] = fmt::format("camera_{}", i);
  }
  for (const fs::path& dir : {bundle_dir, bundle_dir.parent_path()}) {
    if (std::find(search_dirs.begin(), search_dirs.end(), dir) == search_dirs.end()) {
      search_dirs.push_back(dir);
    }
  }

  // Registered cameras -> cameras and images.
  const Eigen::Matrix3d flip = Eigen::Vector3d(1, -1, -1).asDiagonal();
  std::vector<std::optional<Eigen::Vector2d>> principal_point(cameras.size());
  size_t unknown_sizes = 0;
  for (size_t i = 0; i < cameras.size(); ++i) {
    const BundlerCamera& c = cameras[i];
    if (c.focal == 0) continue;
    const std::string where = fmt::format("{}:{} (camera {})", file, c.line, i);
    const std::optional<Eigen::Quaterniond> q = QuaternionFromRotationMatrix(flip * c.rotation);
    if (!q) Fail("{}: R is not a rotation matrix", where);
    SfmCamera camera;
    camera.camera_id = static_cast<int64_t>(i);
    camera.model = "RADIAL";
    std::optional<std::pair<int, int>> size;
    if (list) {
      if (auto image_path = FindFile(search_dirs, names[i])) {
        size = ReadImageSize(*image_path);
        if (size) out.source_files.push_back(*image_path);
      }
    }
    Eigen::Vector2d pp(0, 0);
    if (size) {
      camera.width = size->first;
      camera.height = size->second;
      pp = {size->first / 2.0, size->second / 2.0};
    } else {
      ++unknown_sizes;
    }
    principal_point[i] = pp;
    camera.params = {c.focal, pp.x(), pp.y(), c.k1, c.k2};
    out.cameras.push_back(std::move(camera));

    SfmImage image;
    image.image_id = static_cast<int64_t>(i);
    image.camera_id = static_cast<int64_t>(i);
    image.name = names[i];
    image.cam_from_world_rotation = *q;
    image.cam_from_world_translation = flip * c.translation;
    out.images.push_back(std::move(image));
  }
  if (unknown_sizes > 0) {
    out.warnings.push_back(fmt::format(
        "{}: the size of {} of {} registered images is unknown (image file not found or not a "
        "JPEG/PNG): their width/height are unset, cx = cy = 0 and their observations are (x, -y) "
        "relative to the image centre",
        file, unknown_sizes, out.images.size()));
  }

  // Points and their views.
  std::vector<SfmPoint> points;
  points.reserve(static_cast<size_t>(num_points));
  for (int64_t p = 0; p < num_points; ++p) {
    SfmPoint point;
    point.point_id = p;
    for (int k = 0; k < 3; ++k) point.xyz[k] = tokens.Number<double>("a point coordinate");
    std::array<uint8_t, 3> rgb;
    for (auto& c : rgb) {
      const int v = tokens.Number<int>("a colour component");
      if (v < 0 || v > 255)
        Fail("{}:{} (point {}): colour component {} is outside 0-255", file, tokens.line(), p, v);
      c = static_cast<uint8_t>(v);
    }
    point.rgb = rgb;
    const int64_t num_views = tokens.Number<int64_t>("the view list length");
    if (num_views < 0 || static_cast<uint64_t>(num_views) > tokens.remaining() / 8) {
      Fail("{}:{} (point {}): a view list of {} entries cannot fit in the {} bytes that follow",
           file, tokens.line(), p, num_views, tokens.remaining());
    }
    for (int64_t v = 0; v < num_views; ++v) {
      const int64_t camera = tokens.Number<int64_t>("a view's camera index");
      const int64_t key = tokens.Number<int64_t>("a view's key index");
      const double x = tokens.Number<double>("a view's x");
      const double y = tokens.Number<double>("a view's y");
      if (camera < 0 || camera >= num_cameras) {
        Fail("{}:{} (point {}): view {} refers to camera {}, but the file has {} cameras", file,
             tokens.line(), p, v, camera, num_cameras);
      }
      if (!principal_point[camera]) {
        Fail("{}:{} (point {}): view {} refers to camera {}, which is not registered (f = 0)", file,
             tokens.line(), p, v, camera);
      }
      if (key < 0 || key > std::numeric_limits<int32_t>::max()) {
        Fail("{}:{} (point {}): view {} has key index {} out of range", file, tokens.line(), p, v,
             key);
      }
      const Eigen::Vector2d& pp = *principal_point[camera];
      out.observations.push_back({camera, static_cast<int32_t>(key), pp.x() + x, pp.y() - y, p});
    }
    point.track_length = static_cast<int32_t>(num_views);
    points.push_back(std::move(point));
  }
  out.points = std::make_unique<VectorPointSource>(std::move(points));
  return out;
}

}  // namespace geolift::ingest::sfm_internal

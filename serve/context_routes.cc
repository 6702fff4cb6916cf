#include "serve/context_routes.h"

#include <libpq-fe.h>
#include <stdlib.h>
#include <unistd.h>

#include <atomic>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <list>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "core/camera_file.h"
#include "core/npy.h"
#include "lift/lift_db.h"
#include "lift/writers/writers.h"
#include "query/context_files.h"
#include "query/context_images.h"
#include "query/context_output.h"
#include "query/visibility.h"
#include "serve/request_values.h"
#include "serve/server.h"
#include "sql/posed_images.h"

// After Eigen: httplib.h brings <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

namespace geolift::serve {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// ---- request values ---------------------------------------------------------------------------

// "EPSG:N" (or a bare N) -> N.
int ParseCrs(const std::string& text) {
  std::string digits = text;
  for (const char* prefix : {"EPSG:", "epsg:"}) {
    if (digits.rfind(prefix, 0) == 0) digits = digits.substr(5);
  }
  return static_cast<int>(ParseCount(digits, "crs", 999999999));
}

// How deeply a JSON text nests, counted before parsing it: a body of a million '[' is refused
// without building anything.
void CheckNesting(const std::string& body, int max_depth) {
  int depth = 0;
  bool in_string = false;
  for (size_t i = 0; i < body.size(); ++i) {
    const char c = body[i];
    if (in_string) {
      if (c == '\\')
        ++i;
      else if (c == '"')
        in_string = false;
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > max_depth) FailBadRequest("the JSON body nests deeper than {}", max_depth);
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
}

// ---- responses --------------------------------------------------------------------------------

json OrNull(const std::optional<std::string>& text) { return text ? json(*text) : json(); }

void SendFile(httplib::Response& res, std::string bytes, const char* type,
              const std::string& filename) {
  res.set_header("Content-Disposition", "attachment; filename=\"" + filename + "\"");
  // What set_content does, without its copy of the bytes (httplib 0.11 takes a const string&).
  res.body = std::move(bytes);
  res.set_header("Content-Type", type);
}

// A private folder for the encoders that only write files (GDAL's PNG palette and GeoTIFF, the
// model writers): one per server, mode 0700, removed at exit; each response's file is read back
// and removed at once.
class ScratchFiles {
 public:
  ScratchFiles() {
    std::string pattern = (fs::temp_directory_path() / "geolift-serve-XXXXXX").string();
    if (!::mkdtemp(pattern.data())) Fail("cannot make a scratch folder under {}", pattern);
    dir_ = pattern;
  }
  ~ScratchFiles() {
    std::error_code ignored;
    fs::remove_all(dir_, ignored);
  }
  // Calls write(path) for a fresh path ending in `extension`, returns the bytes written there.
  template <typename F>
  std::string Produce(const std::string& extension, F&& write) {
    const fs::path path = dir_ / (std::to_string(next_++) + extension);
    struct Remove {
      const fs::path& p;
      ~Remove() {
        std::error_code ignored;
        fs::remove(p, ignored);
        fs::remove(fs::path(p).replace_extension(".bin"), ignored);
      }
    } remove{path};
    write(path);
    std::ifstream in(path, std::ios::binary);
    std::ostringstream bytes;
    bytes << in.rdbuf();
    return bytes.str();
  }

 private:
  fs::path dir_;
  std::atomic<int64_t> next_{0};
};

ScratchFiles& Scratch() {
  static ScratchFiles files;
  return files;
}

// ---- rendering --------------------------------------------------------------------------------

// The camera centre near enough the model for float coordinates (10,000 km).
constexpr double kMaxCentreDistanceM = 1e7;

// The pixel rays of recently seen intrinsics (most images of a reconstruction share one camera).
class RayCache {
 public:
  std::shared_ptr<const query::PixelRays> For(const Camera& camera) {
    {
      std::lock_guard lock(mutex_);
      for (auto it = entries_.begin(); it != entries_.end(); ++it) {
        if ((*it)->Matches(camera)) {
          entries_.splice(entries_.begin(), entries_, it);
          return entries_.front();
        }
      }
    }
    // Built outside the lock: a new camera's rays do not hold up the renders of known ones.
    // PixelRays refuses (Error: a 400) a camera without finite rays or with a distortion it
    // cannot undo.
    auto rays = std::make_shared<const query::PixelRays>(camera);
    std::lock_guard lock(mutex_);
    entries_.push_front(std::move(rays));
    if (entries_.size() > 16) entries_.pop_back();
    return entries_.front();
  }

 private:
  std::mutex mutex_;
  std::list<std::shared_ptr<const query::PixelRays>> entries_;
};

enum class MapName { kDepth, kRange, kNormals, kLabels, kFeatureIds };

MapName ParseMapName(const std::string& name) {
  if (name == "depth") return MapName::kDepth;
  if (name == "range") return MapName::kRange;
  if (name == "normals") return MapName::kNormals;
  if (name == "labels") return MapName::kLabels;
  if (name == "feature_ids") return MapName::kFeatureIds;
  FailNotFound("no context map '{}': the maps are depth, range, normals, labels, feature_ids",
               name.substr(0, 64));
}

query::RenderOptions RenderFor(const std::vector<MapName>& maps, const SceneSnapshot& scene) {
  query::RenderOptions r;
  r.depth = r.range = r.normals = r.labels = r.feature_ids = false;
  for (MapName m : maps) {
    r.depth |= m == MapName::kDepth;
    r.range |= m == MapName::kRange;
    r.normals |= m == MapName::kNormals;
    r.labels |= m == MapName::kLabels;
    r.feature_ids |= m == MapName::kFeatureIds;
  }
  r.sky_label = static_cast<uint8_t>(scene.legend.sky_id);
  r.unknown_label = static_cast<uint8_t>(scene.legend.unknown_id);
  return r;
}

class Routes {
 public:
  explicit Routes(ServeContext& context) : ctx_(context) {}

  void Register(httplib::Server& http) {
    auto get = [&](const char* pattern,
                   void (Routes::*method)(const httplib::Request&, httplib::Response&)) {
      http.Get(pattern,
               Guarded([this, method](const httplib::Request& req, httplib::Response& res) {
                 (this->*method)(req, res);
               }));
    };
    get(R"(/images)", &Routes::Images);
    get(R"(/images/(.+)/context/([a-z_]+)(?:\.(npy|png|tif))?)", &Routes::ContextMap);
    get(R"(/images/(.+)/features)", &Routes::ImageFeatures);
    get(R"(/images/(.+))", &Routes::Image);
    get(R"(/surface)", &Routes::Surface);
    get(R"(/model\.(glb|city\.json))", &Routes::Model);
    http.Post("/render", Guarded([this](const httplib::Request& req, httplib::Response& res) {
                Render(req, res);
              }));
  }

 private:
  sql::PosedImageRecord FindImage(const std::string& name) {
    return ctx_.WithDb([&](sql::Connection& conn) {
      try {
        return sql::FindPosedImage(conn, name);
      } catch (const HttpError&) {
        throw;
      } catch (const Error& e) {
        if (PQstatusBroken(conn)) throw;
        FailNotFound("{}", e.what());
      }
    });
  }
  static bool PQstatusBroken(sql::Connection& conn) {
    return PQstatus(conn.raw()) != CONNECTION_OK;
  }

  query::ContextMaps RenderCamera(const SceneSnapshot& scene, const PosedCamera& camera,
                                  const std::vector<MapName>& maps) {
    const int64_t pixels = int64_t{camera.camera.width} * camera.camera.height;
    if (pixels > ctx_.options().max_render_pixels) {
      FailTooLarge("{} x {} is {} pixels; this server renders at most {} (--max-render-pixels)",
                   camera.camera.width, camera.camera.height, pixels,
                   ctx_.options().max_render_pixels);
    }
    camera.camera.Check();
    const Rigid3d cam_from_local = query::CamFromLocal(camera.cam_from_map, scene.origin_map);
    const double distance_m = cam_from_local.Origin().norm();
    if (!(distance_m <= kMaxCentreDistanceM)) {
      FailBadRequest("the camera centre is {:.3g} m from the model; at most {:.0f} km is served",
                     distance_m, kMaxCentreDistanceM / 1000);
    }
    const auto rays = rays_.For(camera.camera);
    query::ContextMaps out;
    scene.rays.Render(*rays, cam_from_local, out, RenderFor(maps, scene));
    return out;
  }

  // GET /images?limit=&offset=
  void Images(const httplib::Request& req, httplib::Response& res) {
    const int64_t limit = req.has_param("limit") ? ParseCount(req.get_param_value("limit"), "limit",
                                                              ctx_.options().max_items)
                                                 : 100;
    const int64_t offset = req.has_param("offset")
                               ? ParseCount(req.get_param_value("offset"), "offset", INT32_MAX)
                               : 0;
    const std::string base = BaseUrl(req);
    json body = ctx_.WithDb([&](sql::Connection& conn) {
      const auto total = conn.Exec("SELECT count(*) FROM posed_images").Int(0, 0);
      const auto r = conn.Query(
          "SELECT name, source, reconstruction, model, width, height, ST_X(center), "
          "ST_Y(center), ST_Z(center) FROM posed_images_named ORDER BY image_id LIMIT $1 OFFSET $2",
          limit, offset);
      json images = json::array();
      for (int i = 0; i < r.Rows(); ++i) {
        const std::string name = std::string(r.Text(i, 0));
        images.push_back(
            {{"name", name},
             {"source", std::string(r.Text(i, 1))},
             {"reconstruction", OrNull(r.OptText(i, 2))},
             {"model", std::string(r.Text(i, 3))},
             {"width", r.Int(i, 4)},
             {"height", r.Int(i, 5)},
             {"center", {r.Double(i, 6), r.Double(i, 7), r.Double(i, 8)}},
             {"href", base + "/images/" + PercentEncode(std::string(r.Text(i, 1)) + "/" + name)}});
      }
      json links = json::array();
      if (offset + r.Rows() < total) {
        links.push_back({{"rel", "next"},
                         {"href", fmt::format("{}/images?limit={}&offset={}", base, limit,
                                              offset + r.Rows())}});
      }
      return json{{"images", images},
                  {"numberMatched", total},
                  {"numberReturned", r.Rows()},
                  {"links", links}};
    });
    SendJson(res, body);
  }

  // GET /images/{name}: the camera file, with the map links.
  void Image(const httplib::Request& req, httplib::Response& res) {
    const sql::PosedImageRecord image = FindImage(req.matches[1]);
    json body = CameraToJson(image.camera);
    body["source"] = image.source;
    body["center"] = {image.center_map.x(), image.center_map.y(), image.center_map.z()};
    const std::string base = BaseUrl(req) + "/images/" + PercentEncode(image.QualifiedName());
    json links = json::array();
    for (const char* map : {"depth", "range", "normals", "labels", "feature_ids"})
      links.push_back({{"rel", map}, {"href", base + "/context/" + map + ".npy"}});
    links.push_back({{"rel", "features"}, {"href", base + "/features"}});
    body["links"] = links;
    SendJson(res, body);
  }

  // GET /images/{name}/context/{map}[.npy|.png|.tif]
  void ContextMap(const httplib::Request& req, httplib::Response& res) {
    const sql::PosedImageRecord image = FindImage(req.matches[1]);
    const MapName map = ParseMapName(req.matches[2]);
    std::string format = req.matches[3].matched ? std::string(req.matches[3]) : "";
    if (format.empty()) format = req.has_param("f") ? req.get_param_value("f") : "npy";
    if (format != "npy" && format != "png" && format != "tif")
      FailBadRequest("f={}: give npy, png or tif", format.substr(0, 16));
    const auto scene = ctx_.scene().Current();
    query::ContextMaps maps = RenderCamera(*scene, image.camera, {map});
    res.set_header("X-Geolift-Lift-Run", std::to_string(scene->lift_run_id));
    const std::string file = std::string(req.matches[2]) + "." + format;
    if (format == "npy")
      return SendFile(res, EncodeNpy(ArrayOf(maps, map)), "application/octet-stream", file);
    if (format == "png") return SendFile(res, PngOf(maps, map, *scene), "image/png", file);
    SendFile(res, TiffOf(maps, map), "image/tiff", file);
  }

  // One map of `m` as an array (H x W, normals H x W x 3), for the .npy and the npz answers.
  static NpyArrayView ArrayOf(const query::ContextMaps& m, MapName map) {
    const size_t h = static_cast<size_t>(m.height), w = static_cast<size_t>(m.width);
    switch (map) {
      case MapName::kDepth:
        return NpyArrayView(m.depth_m, {h, w});
      case MapName::kRange:
        return NpyArrayView(m.range_m, {h, w});
      case MapName::kNormals:
        return NpyArrayView(m.normals_map, {h, w, 3});
      case MapName::kLabels:
        return NpyArrayView(m.labels, {h, w});
      case MapName::kFeatureIds:
        break;
    }
    return NpyArrayView(m.feature_ids, {h, w});
  }

  static std::string Encoded(const cv::Mat& image) {
    std::vector<uint8_t> bytes;
    if (!cv::imencode(".png", image, bytes)) Fail("cannot encode the PNG");
    return std::string(bytes.begin(), bytes.end());
  }

  // depth and range as 16-bit millimetres (0: none), normals as colours, labels as an indexed
  // PNG whose pixel values are the label ids.
  static std::string PngOf(query::ContextMaps& m, MapName map, const SceneSnapshot& scene) {
    switch (map) {
      case MapName::kRange:
        m.depth_m = m.range_m;
        [[fallthrough]];
      case MapName::kDepth:
        return Encoded(query::DepthMillimetreImage(m));
      case MapName::kNormals:
        return Encoded(query::NormalColourImage(m));
      case MapName::kLabels: {
        std::vector<query::LegendEntry> legend;
        for (const auto& [id, name] : scene.legend.names) {
          const auto colour = scene.legend.colours.find(id);
          legend.push_back(
              {id, name,
               colour != scene.legend.colours.end() ? colour->second : std::array<uint8_t, 3>{}});
        }
        return Scratch().Produce(
            ".png", [&](const fs::path& path) { query::WriteLabelPng(path, m, legend); });
      }
      case MapName::kFeatureIds:
        break;
    }
    FailBadRequest("feature_ids have no PNG form (64-bit ids): ask for .npy or .tif");
  }

  static std::string TiffOf(const query::ContextMaps& m, MapName map) {
    return Scratch().Produce(".tif", [&](const fs::path& path) {
      switch (map) {
        case MapName::kDepth:
          return query::WriteGeoTiff(path, m.depth_m.data(), m.width, m.height, 1);
        case MapName::kRange:
          return query::WriteGeoTiff(path, m.range_m.data(), m.width, m.height, 1);
        case MapName::kNormals: {
          query::GeoTiffOptions o;
          o.band_descriptions = {"east", "north", "up"};
          return query::WriteGeoTiff(path, m.normals_map.data(), m.width, m.height, 3, o);
        }
        case MapName::kLabels:
          return query::WriteGeoTiff(path, m.labels.data(), m.width, m.height, 1);
        case MapName::kFeatureIds:
          return query::WriteGeoTiff(path, m.feature_ids.data(), m.width, m.height, 1);
      }
    });
  }

  // GET /images/{name}/features: from the stored visibility when it is current for this model
  // and pose, else from a render now (never rows of an older model).
  void ImageFeatures(const httplib::Request& req, httplib::Response& res) {
    const sql::PosedImageRecord image = FindImage(req.matches[1]);
    const auto scene = ctx_.scene().Current();
    json body = ctx_.WithDb([&](sql::Connection& conn) {
      const bool stored =
          conn.Query(
                  "SELECT 1 FROM current_visibility_runs WHERE image_id = $1 AND lift_run_id = $2",
                  image.id, scene->lift_run_id)
              .Rows() == 1;
      json features = json::array();
      if (stored) {
        const auto r = conn.Query(
            "SELECT feature_id, label, layer, source_id, pixels, share, nearest_depth_m, "
            "median_depth_m FROM features_seen_by($1)",
            image.QualifiedName());
        for (int i = 0; i < r.Rows(); ++i) {
          features.push_back({{"feature_id", r.Int(i, 0)},
                              {"label", std::string(r.Text(i, 1))},
                              {"layer", std::string(r.Text(i, 2))},
                              {"source_id", OrNull(r.OptText(i, 3))},
                              {"pixels", r.Int(i, 4)},
                              {"share", r.Double(i, 5)},
                              {"nearest_depth_m", r.Double(i, 6)},
                              {"median_depth_m", r.Double(i, 7)}});
        }
      } else {
        const query::ImageVisibility v = query::VisibilityOf(
            RenderCamera(*scene, image.camera, {MapName::kDepth, MapName::kFeatureIds}));
        std::vector<int64_t> ids;
        for (const auto& f : v.features) ids.push_back(f.feature_id);
        std::string id_list = "{";
        for (size_t i = 0; i < ids.size(); ++i) id_list += (i ? "," : "") + std::to_string(ids[i]);
        id_list += "}";
        const auto r = conn.Query(
            "SELECT feature_id, label, layer, source_id FROM features_named "
            "WHERE feature_id = ANY($1::bigint[])",
            id_list);
        std::map<int64_t, int> row_of;
        for (int i = 0; i < r.Rows(); ++i) row_of[r.Int(i, 0)] = i;
        std::vector<query::FeatureVisibility> order = v.features;
        std::sort(order.begin(), order.end(), [](const auto& a, const auto& b) {
          return a.pixels != b.pixels ? a.pixels > b.pixels : a.feature_id < b.feature_id;
        });
        for (const auto& f : order) {
          const auto row = row_of.find(f.feature_id);
          if (row == row_of.end()) continue;
          const int i = row->second;
          features.push_back({{"feature_id", f.feature_id},
                              {"label", std::string(r.Text(i, 1))},
                              {"layer", std::string(r.Text(i, 2))},
                              {"source_id", OrNull(r.OptText(i, 3))},
                              {"pixels", f.pixels},
                              {"share", f.share},
                              {"nearest_depth_m", f.nearest_depth_m},
                              {"median_depth_m", f.median_depth_m}});
        }
      }
      return json{{"image", image.QualifiedName()},
                  {"lift_run", scene->lift_run_id},
                  {"from", stored ? "stored" : "rendered"},
                  {"features", features}};
    });
    SendJson(res, body);
  }

  // GET /surface?x=&y=[&crs=EPSG:N]
  void Surface(const httplib::Request& req, httplib::Response& res) {
    if (!req.has_param("x") || !req.has_param("y"))
      FailBadRequest("give x and y (map coordinates), and crs=EPSG:N when not the project's");
    const double x = ParseNumber(req.get_param_value("x"), "x");
    const double y = ParseNumber(req.get_param_value("y"), "y");
    const int srid = req.has_param("crs") ? ParseCrs(req.get_param_value("crs")) : 0;
    json body = ctx_.WithDb([&](sql::Connection& conn) {
      if (srid != 0 &&
          conn.Query("SELECT 1 FROM spatial_ref_sys WHERE srid = $1", srid).Rows() == 0)
        FailBadRequest("crs=EPSG:{}: not a CRS this database knows", srid);
      const auto r =
          conn.Query("SELECT height_m, label, feature_id FROM surface_at($1, $2, $3)", x, y, srid);
      if (r.Rows() == 0) FailNotFound("nothing is lifted at ({}, {})", x, y);
      return json{{"x", x},
                  {"y", y},
                  {"height_m", r.Double(0, 0)},
                  {"label", std::string(r.Text(0, 1))},
                  {"feature_id", r.Int(0, 2)}};
    });
    SendJson(res, body);
  }

  // GET /model.glb | /model.city.json [?bbox=...] [&label=L]
  void Model(const httplib::Request& req, httplib::Response& res) {
    lift::ModelFilter filter;
    if (req.has_param("bbox")) filter.bbox_crs = ParseBbox(req.get_param_value("bbox"));
    for (size_t i = 0; i < req.get_param_value_count("label"); ++i)
      filter.labels.push_back(req.get_param_value("label", i));
    const bool glb = req.matches[1] == "glb";
    const lift::LiftedModel model = ctx_.WithDb([&](sql::Connection& conn) {
      sql::Transaction tx(conn);
      try {
        lift::LiftedModel m = lift::LoadModel(conn, filter);
        tx.Commit();
        return m;
      } catch (const UsageError& e) {
        FailBadRequest("{}", e.what());
      }
    });
    if (glb) {
      SendFile(res,
               Scratch().Produce(".glb", [&](const fs::path& p) { lift::WriteGltf(model, p); }),
               "model/gltf-binary", "model.glb");
    } else {
      SendFile(res,
               Scratch().Produce(".city.json",
                                 [&](const fs::path& p) { lift::WriteCityJson(model, p); }),
               "application/city+json", "model.city.json");
    }
  }

  // POST /render?maps=depth,labels[&compress=1]: a camera file in the body, its maps as an npz.
  void Render(const httplib::Request& req, httplib::Response& res) {
    CheckNesting(req.body, 8);
    json doc;
    try {
      doc = json::parse(req.body);
    } catch (const json::exception& e) {
      FailBadRequest("the body is not JSON: {}", e.what());
    }
    if (!doc.is_object()) FailBadRequest("the body must be a camera object (a camera file)");
    if (!doc.contains("name")) doc["name"] = "render";
    if (!doc.contains("crs")) doc["crs"] = ctx_.scene().Current()->crs;
    const PosedCamera camera = ParseCameraJson(doc, "the request body");
    const auto scene = ctx_.scene().Current();
    if (camera.crs != scene->crs)
      FailBadRequest("the camera is in {}, the model in {}", camera.crs, scene->crs);
    std::vector<MapName> maps;
    std::vector<std::string> names;
    const std::string wanted = req.has_param("maps") ? req.get_param_value("maps")
                                                     : "depth,range,normals,labels,feature_ids";
    std::istringstream parts(wanted);
    std::string part;
    while (std::getline(parts, part, ',')) {
      const MapName m = [&] {
        try {
          return ParseMapName(part);
        } catch (const HttpError& e) {
          FailBadRequest("maps={}: {}", wanted.substr(0, 64), e.what());
        }
      }();
      if (std::find(maps.begin(), maps.end(), m) == maps.end()) {
        maps.push_back(m);
        names.push_back(part);
      }
    }
    if (maps.empty()) FailBadRequest("maps= names no map");
    const bool compress = req.has_param("compress") && req.get_param_value("compress") == "1";
    const query::ContextMaps m = RenderCamera(*scene, camera, maps);
    std::vector<std::pair<std::string, NpyArrayView>> arrays;
    for (size_t i = 0; i < maps.size(); ++i) arrays.emplace_back(names[i], ArrayOf(m, maps[i]));
    res.set_header("X-Geolift-Lift-Run", std::to_string(scene->lift_run_id));
    SendFile(res, EncodeNpz(arrays, compress), "application/octet-stream", "context.npz");
  }

  ServeContext& ctx_;
  RayCache rays_;
};

}  // namespace

std::shared_ptr<void> AddContextRoutes(httplib::Server& http, ServeContext& context) {
  auto routes = std::make_shared<Routes>(context);
  routes->Register(http);
  return routes;
}

}  // namespace geolift::serve

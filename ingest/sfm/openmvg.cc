// OpenMVG sfm_data.json (cereal JSON archive).
//
// Layout: "views", "intrinsics", "extrinsics" and "structure" are arrays of {"key", "value"}
// pairs. Views and intrinsics are cereal pointers: {"polymorphic_id", ["polymorphic_name",]
// "ptr_wrapper": {"id", "data"}}. The first object of a polymorphic type carries the name with
// bit 31 of the id set, later ones only the id; the first occurrence of a pointer carries "data"
// with bit 31 of its id set, later references only the id. Base-class fields may be nested in
// "value0" (cereal::base_class); fields are looked up through those levels.
//
// Intrinsics -> COLMAP models (f = focal_length, (cx, cy) = principal_point; all exact):
//   pinhole              -> PINHOLE f, f, cx, cy
//   pinhole_radial_k1    -> SIMPLE_RADIAL f, cx, cy, k1
//   pinhole_radial_k3    -> RADIAL f, cx, cy, k1, k2 when k3 == 0, else
//                           FULL_OPENCV f, f, cx, cy, k1, k2, 0, 0, k3, 0, 0, 0
//   pinhole_brown_t2     -> OPENCV f, f, cx, cy, k1, k2, t1, t2 when k3 == 0, else
//                           FULL_OPENCV f, f, cx, cy, k1, k2, t1, t2, k3, 0, 0, 0
//                           (OpenMVG's t1/t2 are OpenCV's p1/p2)
//   fisheye              -> OPENCV_FISHEYE f, f, cx, cy, k1, k2, k3, k4
//   spherical            -> "SPHERICAL" without parameters (a warning)
// Pixel coordinates (principal points, observations) are kept as OpenMVG writes them, as
// openMVG_main_openMVG2Colmap does.
//
// Extrinsics: "rotation" is R = cam_from_world (rows), "center" the camera centre C; t = -R C.
// A view is a registered image when its pose is in "extrinsics" and its intrinsic is defined;
// image_id = id_view, camera_id = the intrinsic's key. Landmarks in "structure" become points
// (id = key, no colour) and their observations {"key": view, "value": {"id_feat", "x"}} the
// observations.
#include <map>
#include <unordered_map>

#include "core/error.h"
#include "ingest/sfm/json_util.h"
#include "ingest/sfm/readers.h"

namespace geolift::ingest::sfm_internal {

namespace {

constexpr int64_t kUndefinedIndex = 4294967295;  // OpenMVG's UndefinedIndexT
constexpr int64_t kCerealNewBit = 0x80000000;
constexpr int64_t kCerealBaseTypeId = 0x40000000;  // the pointer holds exactly its static type

class CerealReader {
 public:
  explicit CerealReader(const JsonDoc& doc) : doc_(doc) {}

  struct Pointee {
    std::string type;  // polymorphic type name; empty for the base type
    const Json* data = nullptr;
  };

  // Resolves {"polymorphic_id", "polymorphic_name"?, "ptr_wrapper": {"id", "data"?}}.
  Pointee Resolve(const Json& value, const std::string& where) {
    Pointee out;
    if (const Json* poly = doc_.OptionalMember(value, "polymorphic_id")) {
      const int64_t id = doc_.Integer(*poly, where + ".polymorphic_id");
      if (id == kCerealBaseTypeId) {
        // Base type: no name.
      } else if (id & kCerealNewBit) {
        out.type =
            doc_.String(doc_.Member(value, "polymorphic_name", where), where + ".polymorphic_name");
        type_names_[id & ~kCerealNewBit] = out.type;
      } else {
        const auto it = type_names_.find(id);
        if (it == type_names_.end()) {
          doc_.FailAt(where,
                      fmt::format("polymorphic_id {} refers to a type not named before", id));
        }
        out.type = it->second;
      }
    }
    const std::string pw = where + ".ptr_wrapper";
    const Json& wrapper = doc_.Member(value, "ptr_wrapper", where);
    const int64_t id = doc_.Integer(wrapper, "id", pw);
    if (id & kCerealNewBit) {
      out.data = &doc_.Member(wrapper, "data", pw);
      pointees_[id & ~kCerealNewBit] = out.data;
    } else {
      const auto it = pointees_.find(id);
      if (it == pointees_.end()) {
        doc_.FailAt(pw, fmt::format("pointer id {} refers to an object not stored before", id));
      }
      out.data = it->second;
    }
    return out;
  }

 private:
  const JsonDoc& doc_;
  std::unordered_map<int64_t, std::string> type_names_;
  std::unordered_map<int64_t, const Json*> pointees_;
};

// obj[key], also looking into cereal's base-class nesting ("value0").
const Json* FindField(const Json& obj, const char* key) {
  const Json* level = &obj;
  for (int depth = 0; depth < 8 && level->is_object(); ++depth) {
    const auto it = level->find(key);
    if (it != level->end()) return &*it;
    const auto base = level->find("value0");
    if (base == level->end()) break;
    level = &*base;
  }
  return nullptr;
}

const Json& Field(const JsonDoc& doc, const Json& obj, const char* key, const std::string& where) {
  if (!obj.is_object())
    doc.FailAt(where, fmt::format("expected an object, got {}", obj.type_name()));
  const Json* v = FindField(obj, key);
  if (!v) doc.FailAt(where, fmt::format("missing key \"{}\"", key));
  return *v;
}

SfmCamera ConvertIntrinsic(const JsonDoc& doc, const std::string& type, const Json& data,
                           int64_t key, const std::string& where,
                           std::vector<std::string>& warnings) {
  SfmCamera camera;
  camera.camera_id = key;
  const int64_t width = doc.Integer(Field(doc, data, "width", where), where + ".width");
  const int64_t height = doc.Integer(Field(doc, data, "height", where), where + ".height");
  if (width <= 0 || height <= 0 || width > 1000000 || height > 1000000) {
    doc.FailAt(where, fmt::format("implausible image size {}x{}", width, height));
  }
  camera.width = static_cast<int>(width);
  camera.height = static_cast<int>(height);
  if (type == "spherical") {
    camera.model = "SPHERICAL";
    warnings.push_back(
        fmt::format("{}: intrinsic {} is spherical: stored as model SPHERICAL "
                    "without parameters",
                    doc.file(), key));
    return camera;
  }
  const double f = doc.Number(Field(doc, data, "focal_length", where), where + ".focal_length");
  const std::vector<double> pp =
      doc.Numbers(Field(doc, data, "principal_point", where), 2, where + ".principal_point");
  const double cx = pp[0], cy = pp[1];
  auto disto = [&](const char* name, size_t n) {
    return doc.Numbers(Field(doc, data, name, where), n, where + "." + name);
  };
  if (type == "pinhole") {
    camera.model = "PINHOLE";
    camera.params = {f, f, cx, cy};
  } else if (type == "pinhole_radial_k1") {
    const auto k = disto("disto_k1", 1);
    camera.model = "SIMPLE_RADIAL";
    camera.params = {f, cx, cy, k[0]};
  } else if (type == "pinhole_radial_k3") {
    const auto k = disto("disto_k3", 3);
    if (k[2] == 0) {
      camera.model = "RADIAL";
      camera.params = {f, cx, cy, k[0], k[1]};
    } else {
      camera.model = "FULL_OPENCV";
      camera.params = {f, f, cx, cy, k[0], k[1], 0, 0, k[2], 0, 0, 0};
    }
  } else if (type == "pinhole_brown_t2") {
    const auto k = disto("disto_t2", 5);  // k1, k2, k3, t1, t2
    if (k[2] == 0) {
      camera.model = "OPENCV";
      camera.params = {f, f, cx, cy, k[0], k[1], k[3], k[4]};
    } else {
      camera.model = "FULL_OPENCV";
      camera.params = {f, f, cx, cy, k[0], k[1], k[3], k[4], k[2], 0, 0, 0};
    }
  } else if (type == "fisheye") {
    const auto k = disto("fisheye", 4);
    camera.model = "OPENCV_FISHEYE";
    camera.params = {f, f, cx, cy, k[0], k[1], k[2], k[3]};
  } else {
    doc.FailAt(where, fmt::format("unsupported intrinsic type \"{}\" (pinhole, pinhole_radial_k1, "
                                  "pinhole_radial_k3, pinhole_brown_t2, fisheye and spherical "
                                  "are read)",
                                  type.empty() ? "(none)" : type));
  }
  return camera;
}

struct ViewInfo {
  std::string name;
  int64_t intrinsic = kUndefinedIndex;
  int64_t pose = kUndefinedIndex;
};

}  // namespace

Reconstruction ReadOpenMvg(const fs::path& sfm_data_json) {
  const JsonDoc doc(sfm_data_json);
  Reconstruction out;
  out.format = "openmvg";
  out.source_files = {sfm_data_json};
  const Json& root = doc.root();
  if (!root.is_object()) {
    Fail("{}: not an OpenMVG sfm_data.json: expected a JSON object, got {}", doc.file(),
         root.type_name());
  }
  CerealReader cereal(doc);

  // In file order (views, then intrinsics): cereal's pointer ids run across both arrays, and a
  // reference can only point back.
  const Json& views = doc.Array(doc.Member(root, "views", "(root)"), "views");
  std::map<int64_t, ViewInfo> view_info;  // by id_view
  std::vector<int64_t> view_order;
  for (size_t i = 0; i < views.size(); ++i) {
    const std::string w = fmt::format("views[{}]", i);
    const int64_t key = doc.Integer(views[i], "key", w);
    const auto pointee = cereal.Resolve(doc.Member(views[i], "value", w), w + ".value");
    const std::string dw = w + ".value.ptr_wrapper.data";
    const Json& data = *pointee.data;
    ViewInfo info;
    info.name = doc.String(Field(doc, data, "filename", dw), dw + ".filename");
    if (const Json* local = FindField(data, "local_path")) {
      const std::string local_path = doc.String(*local, dw + ".local_path");
      if (!local_path.empty()) info.name = (fs::path(local_path) / info.name).string();
    }
    const int64_t id_view = doc.Integer(Field(doc, data, "id_view", dw), dw + ".id_view");
    if (id_view != key) {
      doc.FailAt(w, fmt::format("key {} differs from id_view {}", key, id_view));
    }
    info.intrinsic = doc.Integer(Field(doc, data, "id_intrinsic", dw), dw + ".id_intrinsic");
    info.pose = doc.Integer(Field(doc, data, "id_pose", dw), dw + ".id_pose");
    if (!view_info.emplace(id_view, info).second) {
      doc.FailAt(w, fmt::format("duplicate view id {}", id_view));
    }
    view_order.push_back(id_view);
  }

  const Json& intrinsics = doc.Array(doc.Member(root, "intrinsics", "(root)"), "intrinsics");
  std::map<int64_t, size_t> camera_index;
  for (size_t i = 0; i < intrinsics.size(); ++i) {
    const std::string w = fmt::format("intrinsics[{}]", i);
    const int64_t key = doc.Integer(intrinsics[i], "key", w);
    const auto pointee = cereal.Resolve(doc.Member(intrinsics[i], "value", w), w + ".value");
    if (!camera_index.emplace(key, out.cameras.size()).second) {
      doc.FailAt(w, fmt::format("duplicate intrinsic id {}", key));
    }
    out.cameras.push_back(ConvertIntrinsic(doc, pointee.type, *pointee.data, key,
                                           w + ".value.ptr_wrapper.data", out.warnings));
  }

  struct Pose {
    Eigen::Quaterniond rotation;
    Eigen::Vector3d translation;
  };
  const Json& extrinsics = doc.Array(doc.Member(root, "extrinsics", "(root)"), "extrinsics");
  std::map<int64_t, Pose> poses;
  for (size_t i = 0; i < extrinsics.size(); ++i) {
    const std::string w = fmt::format("extrinsics[{}]", i);
    const int64_t key = doc.Integer(extrinsics[i], "key", w);
    const Json& value = doc.Member(extrinsics[i], "value", w);
    const std::string vw = w + ".value";
    const Json& rows = doc.Array(Field(doc, value, "rotation", vw), vw + ".rotation");
    if (rows.size() != 3) doc.FailAt(vw + ".rotation", "expected 3 rows");
    Eigen::Matrix3d r;
    for (int row = 0; row < 3; ++row) {
      const auto v = doc.Numbers(rows[row], 3, fmt::format("{}.rotation[{}]", vw, row));
      r.row(row) << v[0], v[1], v[2];
    }
    const auto c = doc.Numbers(Field(doc, value, "center", vw), 3, vw + ".center");
    const std::optional<Eigen::Quaterniond> q = QuaternionFromRotationMatrix(r);
    if (!q) doc.FailAt(vw + ".rotation", "not a rotation matrix (orthonormal, determinant +1)");
    const Eigen::Vector3d center(c[0], c[1], c[2]);
    // Use the re-orthonormalised rotation for t so that -R^T t gives back the centre.
    const Eigen::Vector3d t = -(q->toRotationMatrix() * center);
    if (!poses.emplace(key, Pose{*q, t}).second) {
      doc.FailAt(w, fmt::format("duplicate pose id {}", key));
    }
  }

  // Registered views become images.
  std::map<int64_t, bool> registered;  // view id -> has pose and intrinsic
  size_t without_pose = 0, without_intrinsic = 0;
  for (int64_t view_id : view_order) {
    const ViewInfo& info = view_info.at(view_id);
    const auto pose = poses.find(info.pose);
    bool ok = pose != poses.end();
    if (!ok) ++without_pose;
    if (ok && info.intrinsic == kUndefinedIndex) {
      ++without_intrinsic;
      ok = false;
    }
    if (ok && !camera_index.count(info.intrinsic)) {
      Fail("{}: view {} refers to intrinsic {}, which \"intrinsics\" does not have", doc.file(),
           view_id, info.intrinsic);
    }
    registered[view_id] = ok;
    if (!ok) continue;
    SfmImage image;
    image.image_id = view_id;
    image.name = info.name;
    image.camera_id = info.intrinsic;
    image.cam_from_world_rotation = pose->second.rotation;
    image.cam_from_world_translation = pose->second.translation;
    out.images.push_back(std::move(image));
  }
  if (without_pose > 0) {
    out.warnings.push_back(
        fmt::format("{}: {} of {} views have no pose (not registered) and are "
                    "skipped",
                    doc.file(), without_pose, view_order.size()));
  }
  if (without_intrinsic > 0) {
    out.warnings.push_back(fmt::format("{}: {} posed views have no intrinsic and are skipped",
                                       doc.file(), without_intrinsic));
  }

  std::vector<SfmPoint> points;
  if (const Json* structure_json = doc.OptionalMember(root, "structure")) {
    const Json& structure = doc.Array(*structure_json, "structure");
    points.reserve(structure.size());
    std::unordered_map<int64_t, size_t> seen;
    for (size_t i = 0; i < structure.size(); ++i) {
      const std::string w = fmt::format("structure[{}]", i);
      const int64_t key = doc.Integer(structure[i], "key", w);
      const std::string lw = fmt::format("{} (landmark {})", w, key);
      const Json& value = doc.Member(structure[i], "value", lw);
      SfmPoint point;
      point.point_id = key;
      if (!seen.emplace(key, i).second)
        doc.FailAt(lw, fmt::format("duplicate landmark id {}", key));
      const auto x = doc.Numbers(Field(doc, value, "X", lw), 3, lw + ".X");
      point.xyz = {x[0], x[1], x[2]};
      const Json& observations =
          doc.Array(Field(doc, value, "observations", lw), lw + ".observations");
      for (size_t k = 0; k < observations.size(); ++k) {
        const std::string ow = fmt::format("{}.observations[{}]", lw, k);
        const int64_t view_id = doc.Integer(observations[k], "key", ow);
        const Json& obs = doc.Member(observations[k], "value", ow);
        const auto it = registered.find(view_id);
        if (it == registered.end()) {
          doc.FailAt(ow, fmt::format("observation refers to view {}, which \"views\" does not "
                                     "have",
                                     view_id));
        }
        if (!it->second) {
          doc.FailAt(ow, fmt::format("observation refers to view {}, which has no pose", view_id));
        }
        const int64_t feature = doc.Integer(Field(doc, obs, "id_feat", ow), ow + ".id_feat");
        if (feature < 0 || feature > std::numeric_limits<int32_t>::max()) {
          doc.FailAt(ow, fmt::format("feature index {} is out of range", feature));
        }
        const auto px = doc.Numbers(Field(doc, obs, "x", ow), 2, ow + ".x");
        out.observations.push_back(
            {view_id, static_cast<int32_t>(feature), px[0], px[1], point.point_id});
      }
      point.track_length = static_cast<int32_t>(observations.size());
      points.push_back(std::move(point));
    }
  }
  out.points = std::make_unique<VectorPointSource>(std::move(points));
  return out;
}

}  // namespace geolift::ingest::sfm_internal

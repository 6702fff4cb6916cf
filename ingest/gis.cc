#include "ingest/gis.h"

#include <ogrsf_frmts.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <set>
#include <unordered_map>

#include "core/error.h"
#include "core/hash.h"
#include "core/input_file.h"
#include "core/labels.h"
#include "core/progress.h"
#include "ingest/crs.h"
#include "ingest/gdal_util.h"
#include "ingest/label_map.h"
#include "sql/labels.h"
#include "sql/locks.h"
#include "sql/project.h"

namespace fs = std::filesystem;

namespace geolift::ingest {

void GisIngestOptions::Check() const {
  if (path.empty()) FailUsage("no input file given");
  if (label && label_field) FailUsage("--label and --label-field exclude each other");
  if (label && label_map) FailUsage("--label and --label-map exclude each other");
  if (label && !IsValidLabelName(NormalizeLabelText(*label))) {
    FailUsage("--label {}: not a valid label name", *label);
  }
  if (crs) ParseEpsgCode(*crs);
}

namespace {

using GeomPtr = std::unique_ptr<OGRGeometry>;

struct FeatureDeleter {
  void operator()(OGRFeature* f) const { OGRFeature::DestroyFeature(f); }
};
using FeaturePtr = std::unique_ptr<OGRFeature, FeatureDeleter>;

DatasetPtr OpenVector(const fs::path& path) {
  InitGdal();
  if (!fs::exists(path)) Fail("{}: no such file", path.string());
  RequireRegularFileOrDirectory(path);  // GDAL would wait forever on a FIFO with no writer
  GdalErrorCapture capture;
  DatasetPtr ds(
      GDALDataset::Open(path.c_str(), GDAL_OF_VECTOR | GDAL_OF_READONLY | GDAL_OF_VERBOSE_ERROR));
  if (!ds) {
    const std::string why = capture.Failures();
    Fail("{}: not a vector dataset GDAL can read{}", path.string(),
         why.empty() ? " (unknown format, or the file is damaged)" : ": " + why);
  }
  return ds;
}

// Source files in a fixed order, for the content hash.
std::vector<fs::path> SourceFiles(GDALDataset& ds, const fs::path& path) {
  std::vector<fs::path> files;
  char** list = ds.GetFileList();
  for (char** p = list; p && *p; ++p) {
    if (fs::is_regular_file(*p)) files.emplace_back(*p);
  }
  CSLDestroy(list);
  if (files.empty() && fs::is_regular_file(path)) files.push_back(path);
  std::sort(files.begin(), files.end());
  return files;
}

std::string FeatureWhere(const LayerIngestReport& r, const std::string& source_id) {
  return fmt::format("{} layer {} feature {}", r.source, r.layer, source_id);
}

bool AllFinite(const OGRGeometry& g) {
  OGREnvelope env;
  g.getEnvelope(&env);
  // NaN propagates into the envelope only sometimes; walk the points of every ring to be sure.
  auto ring_finite = [](const OGRCurve* curve) {
    const auto* ls = dynamic_cast<const OGRSimpleCurve*>(curve);
    if (!ls) return true;
    for (int i = 0; i < ls->getNumPoints(); ++i) {
      if (!std::isfinite(ls->getX(i)) || !std::isfinite(ls->getY(i))) return false;
    }
    return true;
  };
  auto polygon_finite = [&](const OGRPolygon* poly) {
    for (const OGRCurve* ring : *poly) {
      if (!ring_finite(ring)) return false;
    }
    return true;
  };
  if (const auto* poly = dynamic_cast<const OGRPolygon*>(&g)) return polygon_finite(poly);
  if (const auto* multi = dynamic_cast<const OGRMultiPolygon*>(&g)) {
    for (const OGRPolygon* poly : *multi) {
      if (!polygon_finite(poly)) return false;
    }
    return true;
  }
  return std::isfinite(env.MinX) && std::isfinite(env.MaxX) && std::isfinite(env.MinY) &&
         std::isfinite(env.MaxY);
}

// Keeps only the polygonal parts of `g` as one MultiPolygon (nullptr when there are none).
GeomPtr PolygonalPart(GeomPtr g) {
  if (!g) return nullptr;
  const OGRwkbGeometryType flat = wkbFlatten(g->getGeometryType());
  if (flat == wkbPolygon || flat == wkbMultiPolygon) {
    return GeomPtr(OGRGeometryFactory::forceToMultiPolygon(g.release()));
  }
  if (flat == wkbGeometryCollection) {
    auto out = std::make_unique<OGRMultiPolygon>();
    for (const OGRGeometry* part : *g->toGeometryCollection()) {
      const OGRwkbGeometryType pt = wkbFlatten(part->getGeometryType());
      if (pt == wkbPolygon) {
        out->addGeometry(part);
      } else if (pt == wkbMultiPolygon) {
        for (const OGRPolygon* poly : *part->toMultiPolygon()) out->addGeometry(poly);
      }
    }
    if (out->IsEmpty()) return nullptr;
    return out;
  }
  return nullptr;
}

// EWKB (little endian, with SRID) of a 2D geometry, as PostGIS's binary input reads it.
std::string ToEwkb(const OGRGeometry& g, int srid) {
  const size_t size = g.WkbSize();
  std::string wkb(size, '\0');
  g.exportToWkb(wkbNDR, reinterpret_cast<unsigned char*>(wkb.data()), wkbVariantIso);
  uint32_t type = 0;
  std::memcpy(&type, wkb.data() + 1, 4);
  type |= 0x20000000u;  // has SRID
  std::string out;
  out.reserve(size + 4);
  out.push_back(wkb[0]);
  out.append(reinterpret_cast<const char*>(&type), 4);
  const uint32_t srid_u = static_cast<uint32_t>(srid);
  out.append(reinterpret_cast<const char*>(&srid_u), 4);
  out.append(wkb, 5, std::string::npos);
  return out;
}

// The field names and text values of `f` must be UTF-8 (the database's encoding) without NUL: a
// Latin-1 shapefile without a .cpg would otherwise fail inside the COPY with no file named, or be
// changed silently when its attributes are written as JSON.
void CheckFeatureText(const OGRFeature& f, const std::string& where) {
  for (int i = 0; i < f.GetFieldCount(); ++i) {
    const OGRFieldDefn* defn = f.GetFieldDefnRef(i);
    const std::string name = defn->GetNameRef();
    CheckUtf8Text(name, fmt::format("the field name '{}'", name), where);
    if (!f.IsFieldSetAndNotNull(i)) continue;
    if (defn->GetType() == OFTString) {
      CheckUtf8Text(f.GetFieldAsString(i), fmt::format("the value of field '{}'", name), where);
    } else if (defn->GetType() == OFTStringList) {
      for (char** s = f.GetFieldAsStringList(i); s && *s; ++s)
        CheckUtf8Text(*s, fmt::format("a value of field '{}'", name), where);
    }
  }
}

// GDAL ends a string at a NUL, so a GeoJSON "\u0000" escape would cut the value short, silently:
// refused, with its line, before the file is read.
void CheckNoNulEscape(const fs::path& path) {
  const std::string text = ReadTextFile(path);
  for (size_t at = text.find("\\u0000"); at != std::string::npos;
       at = text.find("\\u0000", at + 1)) {
    size_t backslashes = 0;
    while (backslashes < at && text[at - 1 - backslashes] == '\\') ++backslashes;
    if (backslashes % 2 == 1) continue;  // "\\u0000": an escaped backslash, then "u0000"
    const auto line = 1 + std::count(text.begin(), text.begin() + static_cast<long>(at), '\n');
    Fail("{}:{}: a string holds a NUL character (\\u0000), which would cut it short", path.string(),
         line);
  }
}

nlohmann::json FieldValue(const OGRFeature& f, int i) {
  const OGRFieldDefn* defn = f.GetFieldDefnRef(i);
  switch (defn->GetType()) {
    case OFTInteger:
      if (defn->GetSubType() == OFSTBoolean) return f.GetFieldAsInteger(i) != 0;
      return f.GetFieldAsInteger(i);
    case OFTInteger64:
      return f.GetFieldAsInteger64(i);
    case OFTReal: {
      const double v = f.GetFieldAsDouble(i);
      return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json();
    }
    case OFTIntegerList: {
      int n = 0;
      const int* values = f.GetFieldAsIntegerList(i, &n);
      return nlohmann::json(std::vector<int>(values, values + n));
    }
    case OFTInteger64List: {
      int n = 0;
      const GIntBig* values = f.GetFieldAsInteger64List(i, &n);
      return nlohmann::json(std::vector<int64_t>(values, values + n));
    }
    case OFTRealList: {
      int n = 0;
      const double* values = f.GetFieldAsDoubleList(i, &n);
      nlohmann::json out = nlohmann::json::array();
      for (int k = 0; k < n; ++k)
        out.push_back(std::isfinite(values[k]) ? nlohmann::json(values[k]) : nlohmann::json());
      return out;
    }
    case OFTStringList: {
      nlohmann::json out = nlohmann::json::array();
      for (char** s = f.GetFieldAsStringList(i); s && *s; ++s) out.push_back(*s);
      return out;
    }
    case OFTBinary:
      return nullptr;  // not kept: binary blobs have no place in a JSON attribute
    default:           // strings, dates, times
      return f.GetFieldAsString(i);
  }
}

// Parses a height attribute: a number (or numeric text) in metres. nullopt for null/empty values.
std::optional<double> HeightValue(const OGRFeature& f, int i, const std::string& where) {
  if (!f.IsFieldSetAndNotNull(i)) return std::nullopt;
  const OGRFieldType type = f.GetFieldDefnRef(i)->GetType();
  double v = 0;
  if (type == OFTInteger || type == OFTInteger64 || type == OFTReal) {
    v = f.GetFieldAsDouble(i);
  } else {
    const std::string text = NormalizeLabelText(f.GetFieldAsString(i));
    if (text.empty()) return std::nullopt;
    char* end = nullptr;
    v = std::strtod(text.c_str(), &end);
    if (end == text.c_str() || *end != '\0') {
      Fail("{}: height '{}' is not a number", where, text);
    }
  }
  if (!std::isfinite(v)) Fail("{}: height is not finite", where);
  return v;
}

// Chooses labels for the features of one layer.
class Labeller {
 public:
  Labeller(sql::Connection& conn, const GisIngestOptions& options, const LabelMap* map,
           const std::string& layer_name, const fs::path& path, OGRFeatureDefn& defn,
           LayerIngestReport& report)
      : map_(map), report_(report), ids_(sql::LoadLabelIds(conn)) {
    for (const auto& [name, id] : ids_) names_[id] = name;
    if (options.label) {
      fixed_ = NormalizeLabelText(*options.label);
      Id(*fixed_);
      report_.label_rule = "fixed label " + *fixed_;
      return;
    }
    std::optional<std::string> field = options.label_field;
    if (!field && map) field = map->field;
    if (field) {
      field_index_ = defn.GetFieldIndex(field->c_str());
      if (field_index_ < 0) {
        std::string names;
        for (int i = 0; i < defn.GetFieldCount(); ++i) {
          names += (i ? ", " : "") + std::string(defn.GetFieldDefn(i)->GetNameRef());
        }
        Fail("{} layer {}: no field '{}' to take labels from (fields: {})", path.string(),
             layer_name, *field, names.empty() ? "none" : names);
      }
      report_.label_rule =
          "field " + *field + (map ? " through the label map" : " through the synonyms");
      return;
    }
    // Neither: the layer name, then the file name, through the synonyms.
    std::optional<std::string> label = LabelFromSynonyms(layer_name);
    std::string from = "layer name " + layer_name;
    if (!label) {
      label = LabelFromSynonyms(path.stem().string());
      from = "file name " + path.stem().string();
    }
    if (label) {
      fixed_ = *label;
      report_.label_rule = from + " -> " + *label;
    } else {
      fixed_ = "unknown";
      report_.label_rule = "layer name " + layer_name + " matches no label -> unknown";
      unmapped_layer_ = true;
    }
  }

  // The label id for a feature and the source value it came from.
  std::pair<int, std::optional<std::string>> LabelOf(const OGRFeature& f) {
    if (fixed_) return {Id(*fixed_), std::nullopt};
    std::string value;
    if (f.IsFieldSetAndNotNull(field_index_)) value = f.GetFieldAsString(field_index_);
    const std::string key = NormalizeLabelText(value);
    auto cached = cache_.find(key);
    if (cached == cache_.end()) {
      std::optional<std::string> label;
      if (map_) {
        if (auto it = map_->value_to_label.find(key); it != map_->value_to_label.end())
          label = it->second;
      }
      if (!label && (!map_ || map_->use_synonyms) && !key.empty()) label = LabelFromSynonyms(key);
      cached = cache_.emplace(key, label).first;
    }
    if (!cached->second) {
      ++report_.unmapped_values[value.empty() ? "(empty)" : value];
      return {Id("unknown"), value};
    }
    return {Id(*cached->second), value};
  }

  bool unmapped_layer() const { return unmapped_layer_; }
  const std::string& NameOf(int id) const { return names_.at(id); }

 private:
  // Labels are resolved from a snapshot taken before the COPY starts (no queries during a COPY).
  int Id(const std::string& name) const {
    auto it = ids_.find(name);
    if (it == ids_.end()) {
      std::string names;
      for (const auto& [n, i] : ids_) names += (names.empty() ? "" : ", ") + n;
      Fail("label '{}' is not in the label set ({}); a --label-map can add labels", name, names);
    }
    return it->second;
  }

  const LabelMap* map_;
  LayerIngestReport& report_;
  std::optional<std::string> fixed_;
  int field_index_ = -1;
  bool unmapped_layer_ = false;
  std::unordered_map<std::string, std::optional<std::string>> cache_;
  std::map<std::string, int> ids_;
  std::map<int, std::string> names_;
};

struct ProjectFrame {
  int srid;
  SrsPtr srs;
};

ProjectFrame EnsureProject(sql::Connection& conn, const OGRSpatialReference& layer_srs,
                           OGRLayer& layer, const std::string& what, bool& created) {
  if (auto project = sql::LoadProject(conn)) {
    return {project->srid, SrsFromEpsg(project->srid)};
  }
  // Another command may be fixing the CRS at this moment: wait for it, then take its CRS.
  sql::LockProjectCreation(conn);
  if (auto project = sql::LoadProject(conn)) {
    return {project->srid, SrsFromEpsg(project->srid)};
  }
  OGREnvelope env;
  if (layer.GetExtent(&env, TRUE) != OGRERR_NONE) {
    env.MinX = env.MaxX = env.MinY = env.MaxY = 0;
  }
  const int epsg =
      ChooseProjectEpsg(layer_srs, (env.MinX + env.MaxX) / 2, (env.MinY + env.MaxY) / 2, what);
  InitProject(conn, epsg);
  created = true;
  spdlog::info("project CRS set to EPSG:{} from {}", epsg, what);
  return {epsg, SrsFromEpsg(epsg)};
}

// Removes an earlier ingest of the same layer (same content, or same path and layer name) when
// replacing; refuses otherwise.
std::optional<int64_t> HandleEarlierIngest(sql::Connection& conn, const std::string& hash,
                                           const std::string& source, const std::string& layer,
                                           bool replace) {
  sql::Result same = conn.Query(
      "SELECT id, source_path, to_char(ingested_at, 'YYYY-MM-DD HH24:MI:SS'), content_hash = $1 "
      "FROM layers WHERE (content_hash = $1 OR source_path = $2) AND name = $3 ORDER BY id",
      hash, source, layer);
  if (same.Rows() == 0) return std::nullopt;
  if (!replace) {
    const bool same_content = same.Bool(0, 3);
    Fail(
        "{} layer {}: {} (layer id {}, from {}, ingested {} UTC); use --replace to swap it for "
        "this one",
        source, layer,
        same_content ? "this content was ingested before"
                     : "this file was ingested before with other content",
        same.Int(0, 0), same.Text(0, 1), same.Text(0, 2));
  }
  const int64_t old_id = same.Int(0, 0);
  for (int i = 0; i < same.Rows(); ++i)
    conn.Query("DELETE FROM layers WHERE id = $1", same.Int(i, 0));
  return old_id;
}

// A project is a site (a campus, a town): a layer reaching kFarFromOriginM past its origin most
// likely has a wrong CRS or stray polygons. A warning, as some projects are that large.
void WarnIfFar(const OGREnvelope& extent, const Eigen::Vector3d& origin, const std::string& what) {
  constexpr double kFarFromOriginM = 100e3;
  const double dx =
      std::max(std::abs(extent.MinX - origin.x()), std::abs(extent.MaxX - origin.x()));
  const double dy =
      std::max(std::abs(extent.MinY - origin.y()), std::abs(extent.MaxY - origin.y()));
  const double far_m = std::hypot(dx, dy);
  if (far_m > kFarFromOriginM) {
    spdlog::warn(
        "{}: its polygons reach {:.0f} km from the project's origin ({:.0f}, {:.0f}); check the "
        "layer's CRS, or look for stray polygons",
        what, far_m / 1e3, origin.x(), origin.y());
  }
}

LayerIngestReport IngestLayer(sql::Connection& conn, const GisIngestOptions& options,
                              const LabelMap* label_map, GDALDataset& ds, OGRLayer& layer,
                              const std::string& hash, GisIngestReport& overall) {
  LayerIngestReport report;
  report.source = fs::absolute(options.path).lexically_normal().string();
  report.layer = layer.GetName();
  const std::string what = options.path.string() + " layer " + report.layer;
  CheckUtf8Text(report.source, "the file name", what);
  CheckUtf8Text(report.layer, "the layer name", what);

  // The layer's CRS, or --crs.
  SrsPtr layer_srs;
  if (options.crs) {
    layer_srs = SrsFromUserText(*options.crs);
    if (const OGRSpatialReference* declared = layer.GetSpatialRef()) {
      if (!declared->IsSame(layer_srs.get())) {
        spdlog::warn("{}: declares {}, taken as {} as --crs says", what, DescribeSrs(*declared),
                     *options.crs);
      }
    }
  } else if (const OGRSpatialReference* declared = layer.GetSpatialRef()) {
    layer_srs = CloneSrs(*declared);
  } else {
    Fail("{}: has no CRS (no .prj or CRS record); give it with --crs EPSG:N", what);
  }

  bool created = false;
  ProjectFrame project = EnsureProject(conn, *layer_srs, layer, what, created);
  overall.project_created |= created;
  overall.project_crs = "EPSG:" + std::to_string(project.srid);
  TransformPtr to_project = MakeTransform(*layer_srs, *project.srs, what);
  if (to_project) report.reprojected_from = DescribeSrs(*layer_srs);

  report.replaced_layer_id =
      HandleEarlierIngest(conn, hash, report.source, report.layer, options.replace);

  OGRFeatureDefn* defn = layer.GetLayerDefn();
  Labeller labeller(conn, options, label_map, report.layer, options.path, *defn, report);
  int height_index = -1;
  if (options.height_field) {
    height_index = defn->GetFieldIndex(options.height_field->c_str());
    if (height_index < 0) Fail("{}: no field '{}' for --height-field", what, *options.height_field);
  }
  int id_index = -1;
  if (options.id_field) {
    id_index = defn->GetFieldIndex(options.id_field->c_str());
    if (id_index < 0) Fail("{}: no field '{}' for --id-field", what, *options.id_field);
  }

  nlohmann::json layer_options = {{"label_rule", report.label_rule}};
  if (options.label_field) layer_options["label_field"] = *options.label_field;
  if (options.height_field) layer_options["height_field"] = *options.height_field;
  if (options.id_field) layer_options["id_field"] = *options.id_field;
  if (options.label_map) layer_options["label_map"] = fs::absolute(*options.label_map).string();
  if (options.crs) layer_options["crs"] = *options.crs;
  sql::Result inserted = conn.Query(
      "INSERT INTO layers (name, source_path, source_driver, content_hash, source_crs, "
      "feature_count, options) VALUES ($1, $2, $3, $4, $5, 0, $6::jsonb) RETURNING id",
      report.layer, report.source, std::string(ds.GetDriver()->GetDescription()), hash,
      DescribeSrs(*layer_srs), layer_options.dump());
  report.layer_id = inserted.Int(0, 0);

  const GIntBig total = layer.GetFeatureCount(FALSE);
  Progress progress("ingest " + report.layer, total > 0 ? static_cast<uint64_t>(total) : 0,
                    "features");
  sql::BinaryCopyWriter copy(
      conn,
      "COPY features (layer_id, source_id, label_id, source_label, height_m, "
      "attributes, geom) FROM STDIN (FORMAT binary)");
  std::set<std::string> seen_ids;
  OGREnvelope extent;
  bool have_extent = false;
  GdalErrorCapture capture;
  layer.ResetReading();
  int64_t read = 0;
  while (true) {
    capture.Clear();
    FeaturePtr feature(layer.GetNextFeature());
    if (!capture.Failures().empty()) {
      Fail("{}: cannot read the feature after {} read: {}", what, read, capture.Failures());
    }
    if (!feature) break;
    ++read;
    progress.Add(1);
    std::string source_id = std::to_string(feature->GetFID());
    if (id_index >= 0) {
      if (!feature->IsFieldSetAndNotNull(id_index)) {
        Fail("{}: feature {} has no value in its id field {}", what, feature->GetFID(),
             *options.id_field);
      }
      source_id = feature->GetFieldAsString(id_index);
    }
    if (!seen_ids.insert(source_id).second) {
      Fail("{}: the id {} occurs twice (feature {}){}", what, source_id, feature->GetFID(),
           id_index >= 0 ? "; --id-field must name a unique attribute" : "");
    }
    const std::string where = FeatureWhere(report, source_id);
    CheckFeatureText(*feature, where);

    GeomPtr geom(feature->StealGeometry());
    if (!geom || geom->IsEmpty()) {
      ++report.skipped["no geometry"];
      continue;
    }
    if (OGR_GT_IsNonLinear(geom->getGeometryType())) geom.reset(geom->getLinearGeometry());
    if (geom->Is3D() || geom->IsMeasured()) geom->flattenTo2D();
    const std::string type_name = OGRGeometryTypeToName(wkbFlatten(geom->getGeometryType()));
    geom = PolygonalPart(std::move(geom));
    if (!geom) {
      ++report.skipped[type_name];
      continue;
    }
    if (!AllFinite(*geom)) Fail("{}: has a non-finite (NaN or infinite) coordinate", where);
    if (to_project) {
      capture.Clear();
      if (geom->transform(to_project.get()) != OGRERR_NONE || !AllFinite(*geom)) {
        Fail("{}: cannot be reprojected to the project CRS{}", where,
             capture.Failures().empty() ? "" : ": " + capture.Failures());
      }
    }
    if (!geom->IsValid()) {
      capture.Clear();
      GeomPtr fixed(geom->MakeValid());
      fixed = PolygonalPart(std::move(fixed));
      if (!fixed || fixed->IsEmpty() || !fixed->IsValid()) {
        Fail("{}: invalid polygon that cannot be repaired{}", where,
             capture.Failures().empty() ? "" : " (" + capture.Failures() + ")");
      }
      geom = std::move(fixed);
      report.repaired_ids.push_back(source_id);
    }
    OGREnvelope env;
    geom->getEnvelope(&env);
    if (have_extent) {
      extent.Merge(env);
    } else {
      extent = env;
      have_extent = true;
    }

    auto [label_id, source_label] = labeller.LabelOf(*feature);
    std::optional<double> height_m;
    if (height_index >= 0) height_m = HeightValue(*feature, height_index, where);
    nlohmann::json attributes = nlohmann::json::object();
    for (int i = 0; i < feature->GetFieldCount(); ++i) {
      if (!feature->IsFieldSet(i)) continue;
      attributes[feature->GetFieldDefnRef(i)->GetNameRef()] =
          feature->IsFieldNull(i) ? nlohmann::json() : FieldValue(*feature, i);
    }

    copy.BeginRow(7);
    copy.Int32(static_cast<int32_t>(report.layer_id));
    copy.Text(source_id);
    copy.Int16(static_cast<int16_t>(label_id));
    if (source_label) {
      copy.Text(*source_label);
    } else {
      copy.Null();
    }
    if (height_m) {
      copy.Float8(*height_m);
    } else {
      copy.Null();
    }
    copy.Jsonb(attributes.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
    const std::string ewkb = ToEwkb(*geom, project.srid);
    copy.Bytes(ewkb.data(), ewkb.size());
    ++report.features;
    ++report.labels[labeller.NameOf(label_id)];
  }
  copy.Finish();
  progress.Finish();

  int64_t skipped = 0;
  for (const auto& [reason, n] : report.skipped) skipped += n;
  int64_t unmapped = 0;
  for (const auto& [value, n] : report.unmapped_values) unmapped += n;
  if (labeller.unmapped_layer()) unmapped = report.features;
  conn.Query(
      "UPDATE layers SET feature_count = $2, skipped_count = $3, repaired_count = $4, "
      "unmapped_count = $5 WHERE id = $1",
      report.layer_id, report.features, skipped, static_cast<int64_t>(report.repaired_ids.size()),
      unmapped);
  if (have_extent) {
    const Eigen::Vector3d origin = sql::EnsureProjectOrigin(
        conn, sql::RoundedOrigin(Eigen::Vector3d((extent.MinX + extent.MaxX) / 2,
                                                 (extent.MinY + extent.MaxY) / 2, 0)));
    WarnIfFar(extent, origin, what);
  }
  return report;
}

// init on a project that exists: the same CRS (and origin, if given) is harmless.
bool MatchExistingProject(sql::Connection& conn, const sql::Project& existing, int epsg,
                          const std::optional<std::array<double, 3>>& origin) {
  if (existing.srid != epsg) {
    Fail(
        "the project's CRS is already {}; a database holds one project (use another GEOLIFT_HOME "
        "or --db for another)",
        existing.crs);
  }
  if (origin) {
    const Eigen::Vector3d wanted((*origin)[0], (*origin)[1], (*origin)[2]);
    if (existing.origin && (*existing.origin - wanted).norm() > 1e-9) {
      Fail("the project's origin is already ({}, {}, {})", existing.origin->x(),
           existing.origin->y(), existing.origin->z());
    }
    sql::EnsureProjectOrigin(conn, wanted);
  }
  return false;
}

// Adds the labels `map` declares under `labels:`. A label it maps to that is neither declared
// there nor in the project already is refused: a typo ("buidling") must not become a new label.
void AddLabelsOfMap(sql::Connection& conn, const LabelMap& map, const fs::path& path) {
  const std::map<std::string, int> known = sql::LoadLabelIds(conn);
  for (const std::string& extra : map.ExtraLabels()) {
    const auto declared = map.new_label_colours.find(extra);
    if (declared == map.new_label_colours.end() && !known.count(extra)) {
      std::string names;
      for (const auto& [name, id] : known) names += (names.empty() ? "" : ", ") + name;
      Fail(
          "{}: maps values to the label '{}', which the project does not have ({}); declare a new "
          "label under 'labels:' with its colour ([r, g, b]) or fix the name",
          path.string(), extra, names);
    }
    std::optional<std::array<uint8_t, 3>> colour;
    if (declared != map.new_label_colours.end()) colour = declared->second;
    sql::EnsureLabel(conn, extra, colour);
  }
}

}  // namespace

bool InitProject(sql::Connection& conn, int epsg,
                 const std::optional<std::array<double, 3>>& origin) {
  CheckProjectEpsg(epsg);
  if (auto existing = sql::LoadProject(conn))
    return MatchExistingProject(conn, *existing, epsg, origin);
  // Two commands creating the project at once: the second waits, then finds the first's.
  sql::LockProjectCreation(conn);
  if (auto existing = sql::LoadProject(conn))
    return MatchExistingProject(conn, *existing, epsg, origin);
  SrsPtr srs = SrsFromEpsg(epsg);
  char* wkt = nullptr;
  srs->exportToWkt(&wkt);
  char* proj4 = nullptr;
  srs->exportToProj4(&proj4);
  const std::string wkt_text = wkt ? wkt : "";
  const std::string proj4_text = proj4 ? proj4 : "";
  CPLFree(wkt);
  CPLFree(proj4);
  sql::CreateProject(conn, epsg, wkt_text, proj4_text);
  if (origin)
    sql::EnsureProjectOrigin(conn, Eigen::Vector3d((*origin)[0], (*origin)[1], (*origin)[2]));
  return true;
}

GisIngestReport IngestGis(sql::Connection& conn, const GisIngestOptions& options) {
  options.Check();
  // Concurrent ingests of a layer (the same file, or one with the same name) take turns: the second
  // then sees the first's layer and says so, as it would had it come later.
  sql::LockProjectCreation(conn);
  std::optional<LabelMap> label_map;
  if (options.label_map) label_map = LabelMap::Load(*options.label_map);
  if (label_map) AddLabelsOfMap(conn, *label_map, *options.label_map);
  DatasetPtr ds = OpenVector(options.path);
  const std::string driver = ds->GetDriver()->GetDescription();
  if ((driver == "GeoJSON" || driver == "GeoJSONSeq") && fs::is_regular_file(options.path))
    CheckNoNulEscape(options.path);
  const std::string hash = ContentHashOfFiles(SourceFiles(*ds, options.path));

  std::vector<OGRLayer*> layers;
  if (options.layers.empty()) {
    for (int i = 0; i < ds->GetLayerCount(); ++i) layers.push_back(ds->GetLayer(i));
  } else {
    for (const std::string& name : options.layers) {
      OGRLayer* layer = ds->GetLayerByName(name.c_str());
      if (!layer) {
        std::string names;
        for (int i = 0; i < ds->GetLayerCount(); ++i)
          names += (i ? ", " : "") + std::string(ds->GetLayer(i)->GetName());
        Fail("{}: no layer '{}' (layers: {})", options.path.string(), name, names);
      }
      layers.push_back(layer);
    }
  }
  if (layers.empty()) Fail("{}: has no vector layers", options.path.string());

  GisIngestReport report;
  for (OGRLayer* layer : layers) {
    report.layers.push_back(
        IngestLayer(conn, options, label_map ? &*label_map : nullptr, *ds, *layer, hash, report));
  }
  if (report.project_crs.empty()) {
    if (auto p = sql::LoadProject(conn)) report.project_crs = p->crs;
  }
  return report;
}

}  // namespace geolift::ingest

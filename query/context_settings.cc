#include "query/context_settings.h"

#include <map>

#include "core/error.h"

namespace geolift::query {

void ContextSettings::Check() const {
  if (format != "npy" && format != "tiff")
    FailUsage("--format must be npy or tiff, not '{}'", format);
  if (api != "stream" && api != "packet" && api != "single")
    FailUsage("--ray-api must be stream, packet or single, not '{}'", api);
  if (!(range_m >= 0)) FailUsage("--range must be 0 or more metres, not {}", range_m);
  WriteOptions();
}

ContextWriteOptions ContextSettings::WriteOptions() const {
  ContextWriteOptions w;
  w.format = format == "tiff" ? ArrayFormat::kTiff : ArrayFormat::kNpy;
  w.compress = compress;
  w.outputs = OutputSelection::Parse(outputs);
  if (contact_sheet) w.outputs.contact_sheet = true;
  w.Check();
  return w;
}

RenderOptions ContextSettings::RenderOptionsFor(const ContextWriteOptions& write,
                                                const LabelLegend& legend) const {
  RenderOptions r;
  r.api = api == "single" ? RayApi::kSingle : api == "packet" ? RayApi::kPacket16 : RayApi::kStream;
  r.sky_label = static_cast<uint8_t>(legend.sky_id);
  r.unknown_label = static_cast<uint8_t>(legend.unknown_id);
  return write.outputs.ToRenderOptions(r);
}

nlohmann::json ContextSettings::ToJson() const {
  return {{"format", format},     {"outputs", outputs}, {"contact_sheet", contact_sheet},
          {"compress", compress}, {"range_m", range_m}, {"ray_api", api}};
}

ContextSettings ContextSettings::FromJson(const nlohmann::json& json) {
  ContextSettings s;
  try {
    s.format = json.at("format").get<std::string>();
    s.outputs = json.at("outputs").get<std::string>();
    s.contact_sheet = json.at("contact_sheet").get<bool>();
    s.compress = json.at("compress").get<bool>();
    s.range_m = json.at("range_m").get<double>();
    s.api = json.at("ray_api").get<std::string>();
  } catch (const nlohmann::json::exception& e) {
    Fail("the context settings {} are not what geolift wrote: {}", json.dump(), e.what());
  }
  s.Check();
  return s;
}

ContextJob ContextJobOf(const sql::PosedImageRecord& record, const std::string& folder) {
  ContextJob job;
  job.name = record.camera.name;
  job.folder = folder;
  job.camera = record.camera;
  job.extra = {{"source", record.source}, {"posed_image_id", record.id}};
  return job;
}

std::vector<ContextJob> ContextJobsOf(const std::vector<sql::PosedImageRecord>& records) {
  std::map<std::string, int> name_count;
  for (const auto& r : records) ++name_count[r.camera.name];
  std::vector<ContextJob> jobs;
  jobs.reserve(records.size());
  for (const auto& r : records) {
    const bool shared = name_count[r.camera.name] > 1;
    jobs.push_back(
        ContextJobOf(r, SafeFolderName(shared ? r.source + "__" + r.camera.name : r.camera.name)));
  }
  return jobs;
}

}  // namespace geolift::query

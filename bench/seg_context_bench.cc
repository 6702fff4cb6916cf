// geolift-bench-seg-context MAPS_DIR --focal F [--trials N] [--threads T]: the seg-context stack of
// one frame's rendered maps (MAPS_DIR/depth.npy, normals.npy, labels.npy, as geolift render
// --outputs depth,normals,labels writes them), timed in parts over N trials: the whole stack
// (ComputeSegContext), the label and normal discs alone (one radius at a time), the depth HOG
// alone, and the float16 conversion. Prints min and median ms per part
// (bench/run_seg_context_bench.sh).
#include <fmt/format.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <ctime>
#include <functional>
#include <iostream>

#include "core/heap.h"
#include "core/npy.h"
#include "segment/depth_hog.h"
#include "segment/disc_histograms.h"
#include "segment/seg_context.h"

namespace geolift::segment {
namespace {

template <typename T>
std::vector<T> Load(const std::string& path) {
  const NpyArray a = ReadNpy(path);
  const auto v = a.Values<T>();
  return {v.begin(), v.end()};
}

double CpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

// Wall time (min, median) and the process's CPU time (median, all threads): on a machine shared
// with other work the wall time waits for the CPU, the CPU time much less.
void Time(const std::string& what, int trials, const std::function<void()>& fn) {
  std::vector<double> ms, cpu;
  for (int t = 0; t < trials; ++t) {
    const auto start = std::chrono::steady_clock::now();
    const double cpu_start = CpuMs();
    fn();
    cpu.push_back(CpuMs() - cpu_start);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                     .count());
  }
  std::sort(ms.begin(), ms.end());
  std::sort(cpu.begin(), cpu.end());
  std::cout << fmt::format("| {} | {:.1f} | {:.1f} | {:.1f} |\n", what, ms.front(),
                           ms[ms.size() / 2], cpu[cpu.size() / 2]);
}

int Main(int argc, char** argv) {
  CLI::App app{"Time the seg-context stack of one frame's maps"};
  std::string dir;
  double focal = 1350;
  int trials = 10;
  unsigned threads = 2;
  app.add_option("MAPS_DIR", dir)->required();
  app.add_option("--focal", focal);
  app.add_option("--trials", trials);
  app.add_option("--threads", threads);
  CLI11_PARSE(app, argc, argv);
  UseHugePageHeap();  // as geolift does
  query::ContextMaps maps;
  const NpyArray depth = ReadNpy(dir + "/depth.npy");
  maps.height = static_cast<int>(depth.shape[0]);
  maps.width = static_cast<int>(depth.shape[1]);
  maps.depth_m = Load<float>(dir + "/depth.npy");
  maps.normals_map = Load<float>(dir + "/normals.npy");
  maps.labels = Load<uint8_t>(dir + "/labels.npy");
  Camera camera;
  camera.width = maps.width;
  camera.height = maps.height;
  camera.params = {focal, focal, maps.width / 2.0, maps.height / 2.0};
  SegContextOptions options;
  options.threads = threads;
  const std::vector<Detection> dets = {{{100, 300, 180, 500}, 0.7, -1},
                                       {{900, 400, 1000, 700}, 0.2, -1}};
  std::cout << fmt::format(
      "{} x {}, f = {} px, {} thread(s), {} trials\n\n| part | wall min ms | wall median ms | CPU "
      "median ms |\n|---|---|---|---|\n",
      maps.width, maps.height, focal, threads, trials);
  SegStack stack;
  Time("whole stack (38 channels), a new buffer each time", trials,
       [&] { stack = ComputeSegContext(maps, camera, &dets, options); });
  Time("whole stack (38 channels), the buffer reused", trials,
       [&] { ComputeSegContextInto(maps, camera, &dets, options, stack); });
  std::vector<float> out(maps.Pixels() * 4);
  ClassMap labels{maps.width, maps.height, 4, std::vector<uint8_t>(maps.Pixels())};
  for (size_t i = 0; i < maps.Pixels(); ++i) {
    const uint8_t l = maps.labels[i];
    labels.ids[i] = l == 1 ? 0 : l == 2 ? 1 : l == 3 ? 2 : l == 5 ? 3 : kUntracked;
  }
  for (double deg : options.radii_deg) {
    const double r = DiscRadiusPx(camera, deg);
    Time(fmt::format("label discs r = {} deg ({:.0f} px), 4 channels", deg, r), trials,
         [&] { DiscClassFractions(labels, r, out.data(), 4, 0, threads); });
  }
  DepthHogOptions hog;
  hog.threads = threads;
  int cx = 0, cy = 0;
  Time("depth HOG cells", trials,
       [&] { DepthHogCells(maps.depth_m, maps.width, maps.height, hog, &cx, &cy); });
  std::vector<Float16, NoInitAllocator<Float16>> half(stack.data.size());
  Time("float16 conversion (one thread)", trials,
       [&] { FloatsToHalves(stack.data.data(), half.data(), half.size()); });
  return 0;
}

}  // namespace
}  // namespace geolift::segment

int main(int argc, char** argv) { return geolift::segment::Main(argc, argv); }

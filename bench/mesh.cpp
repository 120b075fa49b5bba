// Mesh preparation (issue 2, §5.2 / Table 5-1): load + weld + check of an ~80k-facet binary STL
// — the dissertation's "data compression" took 89.9 s for its 81,200-facet pelvis; target here
// < 50 ms — and remeshing to 4 mm. Peak resident memory (VmHWM) is reported as a counter.
#include <benchmark/benchmark.h>

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "orthosim/mesh/checks.hpp"
#include "orthosim/mesh/io.hpp"
#include "orthosim/mesh/primitives.hpp"
#include "orthosim/mesh/remesh.hpp"
#include "orthosim/mesh/weld.hpp"

namespace {
namespace fs = std::filesystem;
using namespace orthosim::mesh;

/// VmHWM from /proc/self/status, in MiB (0 when unavailable).
double peak_rss_mib() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::strtod(line.c_str() + 6, nullptr) / 1024.0;
  }
  return 0;
}

fs::path stl_path() {
  return fs::temp_directory_path() / ("orthosim-bench-mesh-" + std::to_string(::getpid()) + ".stl");
}

void remove_stl() {
  std::error_code ec;
  fs::remove(stl_path(), ec);
}

/// An icosphere of 81,920 facets (the pelvis of Table 5-1 has 81,200), radius 60 mm so that
/// its edges (≈ 1.1 mm) are bone-like, written once as a triangle-soup binary STL.
const fs::path& pelvis_sized_stl() {
  static const fs::path path = [] {
    const fs::path p = stl_path();
    write_mesh(p, make_icosphere(Eigen::Vector3d(10, 20, 30), 60.0, 6));
    std::atexit(remove_stl);
    return p;
  }();
  return path;
}

void BM_LoadWeldCheck80kStl(benchmark::State& state) {
  const fs::path& path = pelvis_sized_stl();
  std::size_t before = 0, after = 0;
  for (auto _ : state) {
    TriangleMesh m = read_mesh(path);
    before = m.vertex_count();
    weld(m);
    after = m.vertex_count();
    const MeshCheck check = check_mesh(m);
    if (!check.valid_solid()) state.SkipWithError("benchmark mesh is not a valid solid");
    benchmark::DoNotOptimize(check);
  }
  state.counters["facets"] = 81920;
  state.counters["vertices_before"] = static_cast<double>(before);
  state.counters["vertices_after"] = static_cast<double>(after);
  state.counters["peak_rss_MiB"] = peak_rss_mib();
}
BENCHMARK(BM_LoadWeldCheck80kStl)->Unit(benchmark::kMillisecond);

/// Remeshing the 80k-facet sphere scaled up (radius 250 mm, edges ≈ 4.6 mm) to 4 mm: most
/// edges get split once, the worst case for one round.
void BM_Remesh80kTo4mm(benchmark::State& state) {
  const TriangleMesh base = make_icosphere(Eigen::Vector3d::Zero(), 250.0, 6);
  std::size_t out = 0;
  for (auto _ : state) {
    state.PauseTiming();
    TriangleMesh m = base;
    state.ResumeTiming();
    const RemeshReport r = remesh_max_edge(m, 4.0);
    out = r.triangles_after;
    benchmark::DoNotOptimize(m);
  }
  state.counters["facets_in"] = static_cast<double>(base.triangle_count());
  state.counters["facets_out"] = static_cast<double>(out);
  state.counters["peak_rss_MiB"] = peak_rss_mib();
}
BENCHMARK(BM_Remesh80kTo4mm)->Unit(benchmark::kMillisecond);

/// The whole `mesh prepare` pipeline on the 80k-facet STL: load, weld, orient, remesh to 4 mm
/// (nothing to split at 1.1 mm edges: the remesh is the edge-table pass that proves it).
void BM_Prepare80kStl(benchmark::State& state) {
  const fs::path& path = pelvis_sized_stl();
  for (auto _ : state) {
    TriangleMesh m = read_mesh(path);
    weld(m);
    orient(m, path.string());
    remesh_max_edge(m, 4.0);
    benchmark::DoNotOptimize(m);
  }
  state.counters["peak_rss_MiB"] = peak_rss_mib();
}
BENCHMARK(BM_Prepare80kStl)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();

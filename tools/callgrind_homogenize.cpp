// Instruction counts of the homogenizer under valgrind's callgrind (immune to machine load):
// the bench's 640x480 scenes (tools/bench_homogenize.py: room, or random), from_fov(90),
// height [0.02, 0.5], one thread; `cloud` runs Homogenizer::homogenize<float> on the (P, 3)
// cloud, `depth` runs from_depth<uint16_t> (footprint off) on the millimetre image, `depthfp`
// the same with the footprint (the default). Per call = (Ir of N calls - Ir of 1 call) / (N - 1),
// which leaves out the first call's tables. Not part of the build. Arguments:
// cloud|depth|depthfp|depth32 [calls] [room|random] (depth32: from_depth<float> on the image in
// metres, as the bench's float32 case).
//   .venv/bin/python tools/callgrind_homogenize.py   # writes /tmp/hsr_prof/{room,random}_{cloud.f32,u16.bin}
//   g++ -O3 -DNDEBUG -fno-math-errno -fno-trapping-math -std=c++17 -Icpp/include \
//     -I.venv/lib/python3.11/site-packages/cmeel.prefix/include/eigen3 tools/callgrind_homogenize.cpp \
//     cpp/src/homogenize.cpp cpp/src/binner.cpp cpp/src/depth_*.cpp cpp/src/sweep_tables.cpp \
//     cpp/src/scan_spec.cpp cpp/src/thread_pool.cpp -lpthread -o /tmp/hsr_prof/prof
//   valgrind --tool=callgrind /tmp/hsr_prof/prof depth 21   # and: prof depth 1 (cloud likewise)
//   valgrind --tool=callgrind /tmp/hsr_prof/prof depth 21 random   # the random scene
// Per source line (add -g to the g++ line): callgrind_annotate --auto=yes callgrind.out.<pid>
#include <cmath>
#include <cstdio>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>
#include "hsr/homogenize.hpp"
int main(int argc, char** argv) {
  const char* what = argc > 1 ? argv[1] : "cloud";
  int reps = argc > 2 ? atoi(argv[2]) : 10;
  const std::string scene = argc > 3 ? argv[3] : "room";
  FILE* f = fopen(("/tmp/hsr_prof/" + scene + "_cloud.f32").c_str(), "rb");
  if (!f) return fprintf(stderr, "no scene %s: run tools/callgrind_homogenize.py\n", scene.c_str()), 1;
  std::vector<float> cloud(640 * 480 * 3);
  fread(cloud.data(), 4, cloud.size(), f); fclose(f);
  f = fopen(("/tmp/hsr_prof/" + scene + "_u16.bin").c_str(), "rb");
  if (!f) return fprintf(stderr, "no scene %s: run tools/callgrind_homogenize.py\n", scene.c_str()), 1;
  std::vector<std::uint16_t> mm(640 * 480);
  fread(mm.data(), 2, mm.size(), f); fclose(f);
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  T(0, 3) = 0.05; T(2, 3) = 0.2;
  hsr::ScanSpec spec = hsr::ScanSpec::from_fov(90.0);
  hsr::Homogenizer h(spec, T, 0.02, 0.5, 1);
  float out[64];
  double s = 0;
  for (int r = 0; r < reps; ++r) {
    if (!strcmp(what, "cloud")) {
      hsr::PointsView<float> v; v.data = cloud.data(); v.rows = 1; v.cols = 640 * 480;
      h.homogenize(v, out);
    } else if (!strcmp(what, "depth32")) {  // the float32 metre image of the bench (0: NaN)
      static std::vector<float> metres;
      if (metres.empty())
        for (std::uint16_t v : mm) metres.push_back(v ? float(v) / 1000.0f : NAN);
      hsr::DepthView<float> d; d.data = metres.data(); d.rows = 480; d.cols = 640;
      d.row_stride = 640; d.scale = 1.0;
      const double fx = 320.0 / std::tan(M_PI / 4);
      hsr::PinholeIntrinsics K{fx, fx, 319.5, 239.5};
      h.from_depth(d, K, false, out);
    } else {
      hsr::DepthView<std::uint16_t> d; d.data = mm.data(); d.rows = 480; d.cols = 640;
      d.row_stride = 640; d.scale = 0.001;
      const double fx = 320.0 / std::tan(M_PI / 4);  // as the bench computes it
      hsr::PinholeIntrinsics K{fx, fx, 319.5, 239.5};
      h.from_depth(d, K, !strcmp(what, "depthfp"), out);
    }
    s += out[3];
  }
  printf("%g\n", s);
}

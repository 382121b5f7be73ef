// Random trials of the column sweep's slots (branch h-depth3), run under ASan + UBSan:
//   g++ -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all -std=c++17 -Icpp/include \
//     -I.venv/lib/python3.11/site-packages/cmeel.prefix/include/eigen3 docs/results/homogenize/sweep_trials.cpp \
//     cpp/src/homogenize.cpp cpp/src/scan_spec.cpp cpp/src/thread_pool.cpp -lpthread -o /tmp/trials && /tmp/trials 300
// At 3bfcc39: "300 trials, 65904 beams, 12802 finite, 0 differ", no sanitizer report. With a
// temporary counter in the kernel: 23,395 slot passes (run x row), 10,020 rows with flagged
// pixels, 141,583 flagged pixels (too close, or between segments): the slots and the flags ran.
#include <cmath>
#include <cstdio>
#include <cstdint>
#include <cstring>
#include <random>
#include <vector>
#include "hsr/homogenize.hpp"
int main(int argc, char** argv) {
  const int trials = argc > 1 ? atoi(argv[1]) : 200;
  std::mt19937_64 rng(12345);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  long beams = 0, finite = 0, bad = 0;
  for (int t = 0; t < trials; ++t) {
    const int W = 16 + int(U(rng) * 300), H = 1 + int(U(rng) * 60);
    const double fov = 40 + U(rng) * 60;
    hsr::ScanSpec spec = U(rng) < 0.5 ? hsr::ScanSpec::from_fov(30 + U(rng) * 300)
                                      : hsr::ScanSpec::laser(8 + int(U(rng) * 360));
    // t = 0 (any yaw) or an offset along robot x with the view in front: monotone columns
    const double off = U(rng) < 0.2 ? 0.0 : U(rng) * 0.4;
    const double yaw = off == 0.0 ? (U(rng) - 0.5) * 6.0 : (U(rng) - 0.5);
    Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
    Eigen::Matrix3d Rc;
    Rc << 0, 0, 1, -1, 0, 0, 0, -1, 0;
    Eigen::Matrix3d Rz;
    Rz << std::cos(yaw), -std::sin(yaw), 0, std::sin(yaw), std::cos(yaw), 0, 0, 0, 1;
    T.topLeftCorner<3, 3>() = Rz * Rc;
    T(0, 3) = off, T(1, 3) = 0.0, T(2, 3) = 0.1 + U(rng) * 0.3;
    hsr::HomogenizerOptions o1, o2;
    if (U(rng) < 0.3) o1.aperture = o2.aperture = spec.angle_increment() * (0.05 + 0.4 * U(rng));
    if (U(rng) < 0.4) o1.min_depth = 0.05 + 0.4 * U(rng);
    o2.min_depth = o1.min_depth ? *o1.min_depth : 0.0;
    const double zlo = -0.2 + 0.2 * U(rng), zhi = zlo + 0.1 + U(rng);
    hsr::Homogenizer sweep(spec, T, zlo, zhi, 1 + (U(rng) < 0.3), o1), pp(spec, T, zlo, zhi, 1, o2);
    std::vector<std::uint16_t> mm(W * H);
    std::vector<float> mf(W * H);
    const bool smooth = U(rng) < 0.3;
    for (int i = 0; i < W * H; ++i) {
      double d = smooth ? 500 + 3000 * std::abs(std::sin(i * 0.01)) : 10 + U(rng) * 5000;
      const double r = U(rng);
      if (r < 0.05) d = 0;
      else if (r < 0.06) d = 65535;
      else if (r < 0.1) d = 10 + U(rng) * 300;
      mm[i] = static_cast<std::uint16_t>(d);
      mf[i] = float(mm[i]);
    }
    const double fx = (W / 2.0) / std::tan(fov * M_PI / 360.0);
    const hsr::PinholeIntrinsics K{fx, fx, (W - 1) / 2.0, (H - 1) / 2.0};
    for (int fp = 0; fp < 2; ++fp) {
      hsr::DepthView<std::uint16_t> a; a.data = mm.data(); a.rows = H; a.cols = W; a.row_stride = W; a.scale = 0.001;
      hsr::DepthView<float> b; b.data = mf.data(); b.rows = H; b.cols = W; b.row_stride = W; b.scale = 0.001;
      std::vector<float> x(spec.n_beams()), y(spec.n_beams());
      sweep.from_depth(a, K, fp, x.data());
      pp.from_depth(b, K, fp, y.data());
      for (int i = 0; i < spec.n_beams(); ++i) {
        ++beams;
        finite += std::isfinite(y[i]);
        if (std::memcmp(&x[i], &y[i], 4) != 0) {
          if (bad < 10) printf("trial %d fp %d beam %d: sweep %.9g per-pixel %.9g\n", t, fp, i, x[i], y[i]);
          ++bad;
        }
      }
    }
  }
  printf("%d trials, %ld beams, %ld finite, %ld differ\n", trials, beams, finite, bad);
  return bad != 0;
}

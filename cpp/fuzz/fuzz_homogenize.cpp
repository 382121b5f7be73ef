// libFuzzer target: ScanSpec, Homogenizer (points of both precisions, any strides inside the
// buffer) and from_depth (every depth type, footprint on and off), with and without the options
// (aperture, min_depth, mark_unseen). Bad arguments must end in std::invalid_argument; anything
// else (a crash, a sanitizer report) is a finding.
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <vector>

#include "fuzz_input.hpp"
#include "hsr/homogenize.hpp"

namespace {

hsr::ScanSpec make_spec(hsr_fuzz::Input& in) {
  switch (in.byte() % 3) {
    case 0:
      return hsr::ScanSpec::laser(in.in_range(1, 720), in.real(), in.real());
    case 1:
      return hsr::ScanSpec::from_fov(in.real(), in.real(), in.real());
    default:
      return hsr::ScanSpec(in.real(), in.real(), in.real(), in.real(), in.real());
  }
}

template <typename T>
void points(hsr_fuzz::Input& in, const hsr::Homogenizer& h) {
  // An organized rows x cols cloud with any strides that stay inside the buffer: point (r, c)
  // coordinate k at r * row_stride + c * col_stride + k * coord_stride.
  hsr::PointsView<T> view;
  view.rows = in.in_range(0, 8);
  view.cols = in.in_range(0, 24);
  view.coord_stride = 1 + in.byte() % 2;
  view.col_stride = 3 * view.coord_stride + in.byte() % 2;
  view.row_stride = view.cols * view.col_stride + in.byte() % 3;
  std::vector<T> buf(
      static_cast<std::size_t>(view.rows * view.row_stride + 3 * view.coord_stride + 1));
  for (auto& v : buf) v = in.value<T>();
  view.data = buf.data();
  std::vector<float> out(static_cast<std::size_t>(h.spec().n_beams()));
  h.homogenize(view, out.data());
}

template <typename T>
void depth(hsr_fuzz::Input& in, const hsr::Homogenizer& h) {
  const int rows = in.in_range(0, 8), cols = in.in_range(0, 16);
  std::vector<T> buf(static_cast<std::size_t>(rows * cols) + 1);
  for (auto& v : buf) v = in.value<T>();
  hsr::DepthView<T> d;
  d.data = buf.data();
  d.rows = rows;
  d.cols = cols;
  d.row_stride = cols;
  d.col_stride = 1;
  d.scale = in.real();
  const hsr::PinholeIntrinsics K{in.real(), in.real(), in.real(), in.real()};
  std::vector<float> out(static_cast<std::size_t>(h.spec().n_beams()));
  h.from_depth(d, K, in.byte() & 1, out.data());
}

// An operation byte of kWithOptions or more runs its call on a Homogenizer with options drawn
// from the bytes after it; below, on the plain one (no regression input holds such a byte, so
// they replay as they were found).
constexpr std::uint8_t kWithOptions = 240;

hsr::HomogenizerOptions options(hsr_fuzz::Input& in) {
  hsr::HomogenizerOptions o;
  const std::uint8_t f = in.byte();
  if (f & 1) o.aperture = in.real();
  if (f & 2) o.min_depth = in.real();
  o.mark_unseen = (f & 4) != 0;
  return o;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  hsr_fuzz::Input in(data, size);
  try {
    const hsr::ScanSpec spec = make_spec(in);
    if (spec.n_beams() > 100000) return 0;  // a valid but huge spec: memory, not a bug
    Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
    if (in.byte() & 1) {
      for (int i = 0; i < 3; ++i) T(i, 3) = in.real();
    }
    const double zmin = in.real(), zmax = in.real();
    const hsr::Homogenizer plain(spec, T, zmin, zmax, 1);
    while (!in.empty()) {
      const std::uint8_t op = in.byte();
      std::optional<hsr::Homogenizer> with;
      if (op >= kWithOptions) with.emplace(spec, T, zmin, zmax, 1, options(in));
      const hsr::Homogenizer& h = with ? *with : plain;
      switch (op % 5) {
        case 0:
          points<float>(in, h);
          break;
        case 1:
          points<double>(in, h);
          break;
        case 2:
          depth<float>(in, h);
          break;
        case 3:
          depth<double>(in, h);
          break;
        default:
          depth<std::uint16_t>(in, h);
          break;
      }
    }
  } catch (const std::invalid_argument&) {
    // documented: a bad argument
  }
  return 0;
}

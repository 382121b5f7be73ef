// A libFuzzer-compatible main for compilers without -fsanitize=fuzzer (gcc): replays every
// file given (or inside a folder given), then feeds pseudo-random inputs until
// -max_total_time=S seconds have passed. No coverage feedback: a weaker fuzzer, the same
// targets and sanitizers.
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace {
void run_file(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::vector<std::uint8_t> buf((std::istreambuf_iterator<char>(f)),
                                std::istreambuf_iterator<char>());
  LLVMFuzzerTestOneInput(buf.data(), buf.size());
}
}  // namespace

int main(int argc, char** argv) {
  double seconds = 10.0;
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], "-max_total_time=", 16) == 0) {
      seconds = std::atof(argv[i] + 16);
    } else if (argv[i][0] != '-') {
      std::filesystem::path p(argv[i]);
      if (std::filesystem::is_directory(p)) {
        for (const auto& e : std::filesystem::directory_iterator(p)) run_file(e.path());
      } else if (std::filesystem::exists(p)) {
        run_file(p);
      }
    }
  }
  std::mt19937_64 rng(12345);
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  std::uint64_t runs = 0;
  std::vector<std::uint8_t> buf;
  while (std::chrono::steady_clock::now() < end) {
    buf.resize(rng() % 512);
    for (auto& b : buf) b = static_cast<std::uint8_t>(rng());
    LLVMFuzzerTestOneInput(buf.data(), buf.size());
    ++runs;
  }
  std::printf("standalone fuzz driver: %llu random inputs in %.0f s, no crash\n",
              static_cast<unsigned long long>(runs), seconds);
  return 0;
}

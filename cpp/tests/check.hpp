#pragma once
// A minimal test harness: CHECK records a failure and goes on; main returns the failure count.
#include <cmath>
#include <functional>
#include <iostream>
#include <stdexcept>
#include <string>
#include <vector>

namespace check {

inline int& failures() {
  static int n = 0;
  return n;
}

inline std::vector<std::pair<std::string, std::function<void()>>>& registry() {
  static std::vector<std::pair<std::string, std::function<void()>>> r;
  return r;
}

struct Register {
  Register(const char* name, std::function<void()> f) {
    registry().emplace_back(name, std::move(f));
  }
};

inline int run_all() {
  int passed = 0, failed = 0;
  for (auto& [name, f] : registry()) {
    const int before = failures();
    try {
      f();
    } catch (const std::exception& e) {
      std::cerr << name << ": unexpected exception: " << e.what() << "\n";
      ++failures();
    }
    if (failures() == before) {
      ++passed;
    } else {
      ++failed;
      std::cerr << "FAILED " << name << "\n";
    }
  }
  std::cout << passed << " passed, " << failed << " failed\n";
  return failed == 0 ? 0 : 1;
}

}  // namespace check

#define TEST_CASE(name)                                        \
  static void name();                                          \
  static const check::Register name##_registered(#name, name); \
  static void name()

#define CHECK(cond)                                                              \
  do {                                                                           \
    if (!(cond)) {                                                               \
      std::cerr << __FILE__ << ":" << __LINE__ << ": CHECK(" #cond ") failed\n"; \
      ++check::failures();                                                       \
    }                                                                            \
  } while (0)

#define CHECK_NEAR(a, b, tol)                                                                    \
  do {                                                                                           \
    const double va_ = (a), vb_ = (b);                                                           \
    if (!(std::abs(va_ - vb_) <= (tol))) {                                                       \
      std::cerr << __FILE__ << ":" << __LINE__ << ": " #a " = " << va_ << " vs " #b " = " << vb_ \
                << " (tol " << (tol) << ")\n";                                                   \
      ++check::failures();                                                                       \
    }                                                                                            \
  } while (0)

#define CHECK_THROWS(expr)                                                       \
  do {                                                                           \
    bool threw_ = false;                                                         \
    try {                                                                        \
      (void)(expr);                                                              \
    } catch (const std::invalid_argument&) {                                     \
      threw_ = true;                                                             \
    }                                                                            \
    if (!threw_) {                                                               \
      std::cerr << __FILE__ << ":" << __LINE__ << ": " #expr " did not throw\n"; \
      ++check::failures();                                                       \
    }                                                                            \
  } while (0)

// Like CHECK_THROWS, and the message (what()) must contain the substring msg.
#define CHECK_THROWS_MSG(expr, msg)                                               \
  do {                                                                            \
    bool threw_ = false;                                                          \
    std::string what_;                                                            \
    try {                                                                         \
      (void)(expr);                                                               \
    } catch (const std::invalid_argument& e_) {                                   \
      threw_ = true;                                                              \
      what_ = e_.what();                                                          \
    }                                                                             \
    if (!threw_) {                                                                \
      std::cerr << __FILE__ << ":" << __LINE__ << ": " #expr " did not throw\n";  \
      ++check::failures();                                                        \
    } else if (what_.find(msg) == std::string::npos) {                            \
      std::cerr << __FILE__ << ":" << __LINE__ << ": " #expr " threw \"" << what_ \
                << "\", which does not contain \"" << (msg) << "\"\n";            \
      ++check::failures();                                                        \
    }                                                                             \
  } while (0)

#define TEST_MAIN \
  int main() { return check::run_all(); }

// A small deterministic random generator: the same seed gives the same numbers on every
// platform and library version (std:: distributions do not promise that).
#pragma once

#include <cmath>
#include <cstdint>

namespace embody {

class Random {
 public:
  explicit Random(uint64_t seed) : state_(seed) {}
  // splitmix64
  uint64_t next() {
    uint64_t z = (state_ += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
  }
  double uniform() { return (next() >> 11) * (1.0 / 9007199254740992.0); }  // [0, 1)
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  int index(int n) { return static_cast<int>(uniform() * n); }
  double normal() {  // Box-Muller
    const double u1 = 1.0 - uniform(), u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }
  double normal(double mean, double sd) { return mean + sd * normal(); }
  // An independent stream derived from this seed and a key (subject id, pose index ...).
  static Random derived(uint64_t seed, uint64_t key) {
    Random r(seed ^ (key * 0xd1b54a32d192ed03ull));
    r.next();
    return r;
  }

 private:
  uint64_t state_;
};

// Uniform doubles from the top 53 bits of a 64-bit engine's next number, for code that
// draws from std::mt19937_64 (whose numbers the standard fixes exactly) rather than Random:
// model/pca.cc and model/parts.cc, whose streams are part of the learned models and so
// stay as they are. (std::uniform_real_distribution's output is implementation-defined.)
template <typename Engine>
double uniform53(Engine& engine) {  // [0, 1)
  return static_cast<double>(engine() >> 11) * 0x1p-53;
}
// (0, 1]: (k + 1/2) / 2^53, the middle of the k-th step (the last rounds to 1).
template <typename Engine>
double uniform53Midpoint(Engine& engine) {
  return (static_cast<double>(engine() >> 11) + 0.5) * 0x1p-53;
}

}  // namespace embody

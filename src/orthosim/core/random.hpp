#pragma once
// Reproducible randomness: every random process takes a seed; Monte-Carlo iteration i draws
// from a stream derived from (seed, i), so results do not depend on thread count (DESIGN.md).
#include <cstdint>
#include <random>

namespace orthosim {

/// SplitMix64 finaliser: a bijective mix of 64 bits, used to derive independent stream seeds.
constexpr std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// The generator for stream `stream` of a process seeded with `seed`.
inline std::mt19937_64 make_stream_rng(std::uint64_t seed, std::uint64_t stream) {
  const std::uint64_t a = splitmix64(seed);
  const std::uint64_t b = splitmix64(a ^ splitmix64(stream + 0x632BE59BD9B4E019ull));
  std::seed_seq sequence{static_cast<std::uint32_t>(a), static_cast<std::uint32_t>(a >> 32),
                         static_cast<std::uint32_t>(b), static_cast<std::uint32_t>(b >> 32)};
  return std::mt19937_64(sequence);
}

/// A standard normal draw that is the same on every standard library (std::normal_distribution
/// is implementation-defined): Box–Muller on two 53-bit uniforms.
double standard_normal(std::mt19937_64& rng);

/// A uniform draw in [0, 1) with 53 random bits, portable across standard libraries.
double uniform01(std::mt19937_64& rng);

}  // namespace orthosim

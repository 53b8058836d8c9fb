#pragma once

// The synthetic eyes the benchmarks run on: 512 × 128 × 1024 (lateral × lateral × depth) uint8
// volumes, depth fastest as scanners write them (64 MiB each). Making one takes tens of seconds,
// so each is made once per program.
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <tuple>

#include "geometry/oct/eye_phantom.h"

namespace sclera::bench {

/// The eye of this kind and seed, with depth as optical path (and corneal refraction) when
/// `optics`, and a tool at a seeded random pose when `random_tool`.
inline const Phantom& BenchEye(EyeKind kind, std::uint64_t seed, bool optics, bool random_tool) {
  static std::mutex mutex;
  static std::map<std::tuple<int, std::uint64_t, bool, bool>, std::unique_ptr<Phantom>> eyes;
  const std::lock_guard<std::mutex> lock(mutex);
  auto& eye = eyes[{static_cast<int>(kind), seed, optics, random_tool}];
  if (!eye) {
    PhantomOptions o;
    o.kind = kind;
    o.seed = seed;
    o.size = {512, 128, 1024};
    o.depth_fastest = true;
    o.voxel_type = VoxelType::kUInt8;
    o.optics = optics;
    o.random_tool = random_tool;
    eye = std::make_unique<Phantom>(MakePhantom(o));
  }
  return *eye;
}

}  // namespace sclera::bench

#pragma once

// Linking allocation_counter.cc into a test program replaces its global allocation functions
// with counting ones (malloc and free underneath), so a test can prove a path allocates nothing.

namespace sclera::test {

/// Heap allocations (every operator new) by every thread of the program so far.
[[nodiscard]] long Allocations();
/// Those made by the calling thread so far.
[[nodiscard]] long ThreadAllocations();

}  // namespace sclera::test

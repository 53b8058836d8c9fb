#pragma once

#include <cstdio>
#include <cstdlib>

/// Checks an invariant in every build; on failure prints the location and aborts.
/// For conditions that can only fail through a bug in sclera, never for user input.
#define SCLERA_DEMAND(condition)                                                                 \
  do {                                                                                           \
    if (!(condition)) {                                                                          \
      std::fprintf(stderr, "%s:%d: SCLERA_DEMAND(%s) failed\n", __FILE__, __LINE__, #condition); \
      std::abort();                                                                              \
    }                                                                                            \
  } while (false)

/// Debug-only invariant check (compiled out when NDEBUG is defined).
#ifdef NDEBUG
#define SCLERA_ASSERT(condition) \
  do {                           \
  } while (false)
#else
#define SCLERA_ASSERT(condition) SCLERA_DEMAND(condition)
#endif

#pragma once
// Progress callbacks from long C++ computations (training epochs, batch simulation, sweeps).
//
// The core knows nothing about Python: it calls a std::function. The bindings wrap a Python
// callable in an adapter that re-acquires the GIL, checks for pending signals (Ctrl-C) and
// translates a Python exception into a C++ one that unwinds the computation cleanly. A callback
// returns false to ask the computation to stop early; the computation then throws
// softkoop::Interrupted or returns a partial result, as its documentation says.

#include <functional>

namespace softkoop {

/// Progress report: `done` units of `total` finished (units are defined by the caller).
struct Progress {
  long done = 0;
  long total = 0;
};

using ProgressCallback = std::function<bool(const Progress&)>;

}  // namespace softkoop

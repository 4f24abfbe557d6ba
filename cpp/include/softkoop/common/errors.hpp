#pragma once
// Project exception types. They derive from the standard exceptions so that the bindings map
// them onto the matching Python built-ins (std::invalid_argument -> ValueError,
// std::runtime_error -> RuntimeError) while Python code can still catch the specific type.

#include <stdexcept>
#include <string>

namespace softkoop {

/// Bad input detected by the core (shape, value range, finiteness). Maps to ValueError.
class InvalidArgument : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// A matrix that must be symmetric positive definite is not. Maps to a ValueError subclass.
class NotPositiveDefinite : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// A simulation produced non-finite state. Carries where it happened. Maps to a
/// RuntimeError subclass softkoop.SimulationDiverged.
class SimulationDiverged : public std::runtime_error {
 public:
  SimulationDiverged(const std::string& what, long step, double time, int rod)
      : std::runtime_error(what), step_(step), time_(time), rod_(rod) {}
  long step() const noexcept { return step_; }
  double time() const noexcept { return time_; }
  int rod() const noexcept { return rod_; }

 private:
  long step_;
  double time_;
  int rod_;
};

/// A numerical solver failed in a way the caller should handle (factorisation breakdown,
/// infeasible problem reported as an error). Maps to a RuntimeError subclass.
class SolverError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A valid request the core does not implement (an option combination not supported yet).
/// Maps to NotImplementedError.
class NotImplemented : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

/// Raised from inside a long computation when a user callback asked to stop (or Ctrl-C).
class Interrupted : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace softkoop

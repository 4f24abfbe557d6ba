#pragma once
// Included by isa_begin.hpp, before its target pragma, in the ISA units that use Eigen: the
// standard headers Eigen/Core uses, compiled for the baseline ISA. Their inline functions may be
// merged with other units' copies by the linker, so they must not be compiled for a wider ISA;
// include guards keep Eigen from re-including them below the unit's target pragma.
#include <algorithm>
#include <array>
#include <cassert>
#include <cerrno>
#include <climits>
#include <cmath>
#include <complex>
#include <cstddef>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <iosfwd>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <new>
#include <sstream>
#include <string>
#include <thread>
#include <type_traits>
#include <utility>

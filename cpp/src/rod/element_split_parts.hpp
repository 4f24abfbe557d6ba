#pragma once
// The parts of Rod's per-step kernel calls that element_split.hpp splits over two threads.
// Each returns false, having done nothing, when the rod is not split now (policy, size, or the
// worker busy with another thread's rod): the caller then runs the whole-rod kernel.

#include "rod_kernel_table.hpp"

namespace softkoop::rod::element_split_parts {

/// KernelTable::kinematics_part over the two ranges; with `finite`, the AND of their sums'
/// finiteness (true only if every entry is finite, as the whole pass's sum).
bool kinematics(const kernels::KernelTable& t, const kernels::RodKernelView& v, double prefac,
                int times, bool* finite);
/// internal_forces in phases: lengths; element and Voronoi sweeps; stencils.
bool internal_forces(const kernels::KernelTable& t, const kernels::RodKernelView& v);
/// dynamics (the kick).
bool dynamics(const kernels::KernelTable& t, const kernels::RodKernelView& v, double dt,
              bool consume_external, const kernels::KickDamping* damp);

}  // namespace softkoop::rod::element_split_parts

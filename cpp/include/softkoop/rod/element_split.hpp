#pragma once
// One long rod's explicit step over two cores: the element passes of a step (drifts, internal
// forces, kick; PositionVerlet and PEFRL alike) run on two element ranges, one on the calling
// thread and one on a persistent worker thread, phase by phase where a pass reads its
// neighbours' results (the Voronoi sweep reads the next element's length, the stencils the
// neighbours' element and Voronoi terms). Forcings, constraints, dampers run between the parts on
// the calling thread. Every node and element is computed by the same kernel code as
// in the single-threaded step, so the trajectories are bit-identical whether a rod is split or
// not (cpp/tests/test_rod_element_split.cpp); only the vector kernels (RodIsa Avx2, Avx512) are
// split, the scalar reference path stays serial.
//
// The policy is process-wide. Off (the default) never splits. Auto splits rods of at least
// element_split_min_elements() elements when the machine has two hardware threads and timing
// says the split is faster (element_split.cpp AutoTuner: whether it pays depends on the
// machine's other load, which no fixed bound knows); On splits every rod of at least
// kElementSplitSmallest elements. The environment variable SOFTKOOP_ROD_SPLIT (off, on, auto)
// sets the initial policy. Off is the default; see benchmarks/results/elastica.md, "One rod over
// two cores". A thread
// inside an ElementSplitSuppressed scope never splits (simulate_batch's worker threads: the batch
// already uses the cores), and only one thread at a time can use the worker: a second one steps
// alone.

namespace softkoop::rod {

enum class ElementSplit { Off = 0, On = 1, Auto = 2 };

/// The smallest rod ever split: two ranges of at least 16 elements (two AVX-512 blocks each).
constexpr int kElementSplitSmallest = 32;
/// Auto's default bound [elements]: below it the hand-overs (about ten per step) outweigh half
/// the step's element work even with both cores free (benchmarks/bench_rod.py --split).
constexpr int kElementSplitAutoMinElements = 160;

ElementSplit element_split();
/// Not meant to be called while other threads step rods.
void set_element_split(ElementSplit mode);
/// Auto's bound: rods with at least this many elements are split (>= kElementSplitSmallest).
int element_split_min_elements();
/// Throws InvalidArgument if n < kElementSplitSmallest.
void set_element_split_min_elements(int n);
/// True if a rod of n_elems elements stepped on this thread now would be split (policy,
/// hardware threads, suppression, the rod's kernels being vector ones; not whether the worker is
/// free at that moment).
bool element_split_active(int n_elems);
/// "off", "on" or "auto".
const char* element_split_name(ElementSplit mode);

/// Counters of the split steps since the process started: split kernel calls (jobs), their
/// chunks (one element range of one phase each) and how many of those the worker thread ran;
/// the others ran on the stepping thread (the worker not running at that moment).
struct ElementSplitStats {
  unsigned long long jobs = 0, chunks = 0, worker_chunks = 0;
};
ElementSplitStats element_split_stats();

/// While alive, rods stepped on this thread are not split (nests).
class ElementSplitSuppressed {
 public:
  ElementSplitSuppressed();
  ~ElementSplitSuppressed();
  ElementSplitSuppressed(const ElementSplitSuppressed&) = delete;
  ElementSplitSuppressed& operator=(const ElementSplitSuppressed&) = delete;
};

}  // namespace softkoop::rod
